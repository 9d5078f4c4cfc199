#include "datasets/tunnel_renderer.h"

#include <algorithm>
#include <cmath>
#include <random>

namespace tunnelsam {
namespace {

// SplitMix64: a stateless hash for deterministic procedural texture.
uint64_t Hash(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}
double Unit(uint64_t h) { return (h >> 11) * (1.0 / 9007199254740992.0); }

}  // namespace

double WallAlbedo(const TunnelRenderConfig& c, double s, double theta) {
  double a = c.base_albedo;
  // Ring seams.
  const double m = std::fmod(std::fmod(s, c.seam_spacing) + c.seam_spacing, c.seam_spacing);
  if (m < c.seam_width) a = c.seam_albedo;
  // Longitudinal weld line at the bottom (theta = -pi/2 is straight down in A(s)).
  if (std::abs(std::remainder(theta + M_PI / 2, 2 * M_PI)) < 0.01) a = c.seam_albedo;
  // Rust spots: cells of 10 cm x 0.05 rad, some rusty with a soft round spot.
  const double cs = 0.1, ct = 0.05;
  const int64_t is = static_cast<int64_t>(std::floor(s / cs));
  const int64_t it = static_cast<int64_t>(std::floor(theta / ct));
  const uint64_t h = Hash(c.seed ^ Hash(static_cast<uint64_t>(is) * 73856093ULL ^
                                        static_cast<uint64_t>(it) * 19349663ULL));
  if (Unit(h) < c.rust_density) {
    const double fs = s / cs - is - 0.5, ft = theta / ct - it - 0.5;
    const double r2 = fs * fs + ft * ft;
    if (r2 < 0.2) a = c.rust_albedo + (a - c.rust_albedo) * r2 / 0.2;
  }
  // Fine low-contrast grain.
  a *= 0.92 + 0.16 * Unit(Hash(h ^ static_cast<uint64_t>(std::floor(s * 200)) ^
                               (static_cast<uint64_t>(std::floor(theta * 300)) << 32)));
  return a;
}

GrayImage RenderTunnelImage(const KnotChain& chain, const CameraModel& cam, const Pose& T_W_C,
                            const TunnelRenderConfig& c, uint64_t frame_seed) {
  GrayImage img;
  img.width = cam.width();
  img.height = cam.height();
  img.data.assign(static_cast<size_t>(img.width) * img.height, 0);
  std::mt19937_64 rng(Hash(c.seed ^ Hash(frame_seed)));
  std::normal_distribution<double> noise(0.0, c.noise_sigma);
  const Eigen::Matrix3d R = T_W_C.R();
  const double u_origin = chain.ClosestPoint(T_W_C.p).u;
  for (int y = 0; y < img.height; ++y) {
    for (int x = 0; x < img.width; ++x) {
      const Eigen::Vector2d uv(x, y);
      Eigen::Vector3d ray;
      if (!cam.IsUsable(uv) || !cam.Unproject(uv, &ray)) continue;
      const Eigen::Vector3d d = R * ray;
      const auto hit = chain.IntersectRay(T_W_C.p, d, c.max_range, u_origin);
      double v = 0;
      if (hit) {
        const Eigen::Matrix3d A = chain.FrameA(hit->u);
        const Eigen::Vector3d off = hit->point - chain.Position(hit->u);
        const double theta = std::atan2(off.dot(A.col(2)), off.dot(A.col(1)));
        const double cosi = std::max(0.0, hit->normal.dot(-d));
        const double radiance =
            WallAlbedo(c, hit->s, theta) * cosi * c.led_power / (hit->range * hit->range);
        v = 255.0 * std::pow(std::min(1.0, radiance), c.gamma);
      }
      v += noise(rng);
      img.data[static_cast<size_t>(y) * img.width + x] =
          static_cast<uint8_t>(std::clamp(std::lround(v), 0L, 255L));
    }
  }
  return img;
}

}  // namespace tunnelsam

#include "datasets/camera_renderer.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "datasets/hash.h"

namespace tunnelsam {

bool CameraRenderConfig::IsValid(std::string* why) const {
  if (!(max_range > 0 && seam_spacing > seam_width && rivet_pitch > 0 && led_power > 0 &&
        gamma > 0 && noise_sigma >= 0 && vignetting >= 0 && vignetting < 1 && supersample >= 1 &&
        supersample <= 8)) {
    if (why) *why = "camera render: ranges, spacings, power, gamma > 0; vignetting in [0, 1)";
    return false;
  }
  return true;
}

double WallAlbedo(const CameraRenderConfig& c, double s, double theta, bool wet) {
  double a = c.base_albedo;
  const double m = std::fmod(std::fmod(s, c.seam_spacing) + c.seam_spacing, c.seam_spacing);
  const double arc = theta * 1.5;  // ~metres around the wall (texture scale only)
  if (m < c.seam_width) {
    a = c.seam_albedo;
  } else if (m < c.seam_width + 0.04) {
    // Rivets beside the seam: dark dots of 8 mm radius.
    const double r = std::fmod(std::fmod(arc, c.rivet_pitch) + c.rivet_pitch, c.rivet_pitch);
    const double du = r - 0.5 * c.rivet_pitch, dv = m - c.seam_width - 0.02;
    if (du * du + dv * dv < 0.008 * 0.008) a = 0.08;
  }
  if (std::abs(std::remainder(theta + M_PI / 2, 2 * M_PI)) < 0.01) a = c.seam_albedo;  // weld
  // Peeled coating: lighter irregular patches in 40 cm cells.
  {
    const int64_t is = static_cast<int64_t>(std::floor(s / 0.4)),
                  it = static_cast<int64_t>(std::floor(arc / 0.4));
    const uint64_t h = CellHash(c.seed ^ 0x9eULL, is, it);
    if (UnitFromHash(h) < c.peel_density) {
      const double fs = s / 0.4 - is - 0.5, ft = arc / 0.4 - it - 0.5;
      if (fs * fs + 0.6 * ft * ft < 0.12 + 0.05 * UnitFromHash(Mix64(h))) a = 0.5;
    }
  }
  // Rust spots in 10 cm cells.
  const int64_t is = static_cast<int64_t>(std::floor(s / 0.1)),
                it = static_cast<int64_t>(std::floor(arc / 0.1));
  const uint64_t h = CellHash(c.seed, is, it);
  if (UnitFromHash(h) < c.rust_density) {
    const double fs = s / 0.1 - is - 0.5, ft = arc / 0.1 - it - 0.5;
    const double r2 = fs * fs + ft * ft;
    if (r2 < 0.2) a = c.rust_albedo + (a - c.rust_albedo) * r2 / 0.2;
  }
  // Fine grain.
  a *= 0.92 + 0.16 * UnitFromHash(Mix64(h ^ static_cast<uint64_t>(std::floor(s * 200)) ^
                                        (static_cast<uint64_t>(std::floor(arc * 200)) << 32)));
  if (wet) a *= c.wet_factor;
  return a;
}

GrayImage RenderCameraImage(const Scene& scene, const CameraModel& cam, const Pose& T_W_C,
                            const CameraRenderConfig& c, uint64_t frame_seed, double mist,
                            std::vector<float>* ranges) {
  GrayImage img;
  img.width = cam.width();
  img.height = cam.height();
  img.data.assign(static_cast<size_t>(img.width) * img.height, 0);
  if (ranges) ranges->assign(img.data.size(), 0.0f);
  std::mt19937_64 rng(Mix64(c.seed ^ Mix64(frame_seed)));
  std::normal_distribution<double> noise(0.0, 1.0);
  const Eigen::Matrix3d R = T_W_C.R();
  RayHint hint;
  hint.u_origin = scene.spine().ClosestPoint(T_W_C.p).u;
  hint.s_origin = scene.spine().ArcLength(*hint.u_origin);
  mist = std::clamp(mist, 0.0, 1.0);
  for (int y = 0; y < img.height; ++y) {
    hint.has_neighbour = false;
    for (int x = 0; x < img.width; ++x) {
      // Unprojection below also rejects rays outside the valid field of view.
      if (!cam.MaskAllows(Eigen::Vector2d(x, y))) {
        hint.has_neighbour = false;
        continue;
      }
      const int n = c.supersample;
      double v = 0;
      int in_fov = 0;
      for (int sy = 0; sy < n; ++sy) {
        for (int sx = 0; sx < n; ++sx) {
          const Eigen::Vector2d uv(x + (sx + 0.5) / n - 0.5, y + (sy + 0.5) / n - 0.5);
          Eigen::Vector3d ray;
          if (!cam.Unproject(uv, &ray)) continue;
          ++in_fov;
          const Eigen::Vector3d d = R * ray;
          const auto hit = scene.Intersect(T_W_C.p, d, c.max_range, hint);
          hint.Update(hit);
          if (!hit) continue;
          double albedo = 0;
          switch (hit->material) {
            case Material::kWall:
            case Material::kCorridor:
              albedo = WallAlbedo(c, hit->s, hit->theta, hit->wet);
              break;
            case Material::kGate:
              albedo = 0.6 * WallAlbedo(c, hit->s, hit->theta, false);
              break;
            case Material::kTag:
              albedo = hit->tag_value > 127 ? 0.85 : 0.04;
              break;
            case Material::kPerson:
              albedo = 0.45;
              break;
            case Material::kScaffold:
              albedo = 0.7;
              break;
          }
          const double cosi = std::max(0.0, hit->normal.dot(-d));
          const double angle = std::acos(std::clamp(ray.z(), -1.0, 1.0)) / cam.max_angle();
          const double radiance = albedo * cosi * c.led_power / (hit->range * hit->range) *
                                  (1.0 - c.vignetting * angle * angle);
          v += 255.0 * std::pow(std::min(1.0, radiance), c.gamma);
          if (ranges && sx == n / 2 && sy == n / 2) {
            (*ranges)[static_cast<size_t>(y) * img.width + x] = static_cast<float>(hit->range);
          }
        }
      }
      if (in_fov == 0) {  // outside the valid field of view: stays 0, like masked pixels
        hint.has_neighbour = false;
        continue;
      }
      v /= n * n;
      if (mist > 0) v = (1 - mist) * v + mist * (205.0 + 20.0 * noise(rng));
      v += c.noise_sigma * noise(rng);
      img.data[static_cast<size_t>(y) * img.width + x] =
          static_cast<uint8_t>(std::clamp(std::lround(v), 0L, 255L));
    }
  }
  return img;
}

}  // namespace tunnelsam

#include "datasets/lidar_simulator.h"

#include <cmath>
#include <future>
#include <random>

namespace tunnelsam {

bool LidarSimConfig::IsValid(std::string* why) const {
  if (!(azimuth_step_deg >= 0.01 && azimuth_step_deg <= 10 && fov_up_deg >= fov_down_deg &&
        noise_scale >= 0)) {
    if (why) *why = "lidar sim: azimuth_step_deg in [0.01, 10], fov_up >= fov_down, noise >= 0";
    return false;
  }
  for (double p : {base_dropout, wet_dropout, drain_dropout, drain_multipath}) {
    if (!(p >= 0 && p <= 1)) {
      if (why) *why = "lidar sim: probabilities must be in [0, 1]";
      return false;
    }
  }
  return true;
}

namespace {

// One block of consecutive azimuth steps [a0, a1) with its own random stream.
void SweepBlock(const Scene& scene, const Trajectory& traj, const LidarCalibration& calib,
                const LidarSimConfig& c, double t_start, int a0, int a1, int n_az, uint64_t seed,
                std::vector<LidarPoint>* points, LidarScanStats* st) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n01(0, 1);
  std::uniform_real_distribution<double> uni(0, 1);
  const double period = 1.0 / calib.rate;
  const int rings = calib.rings;
  const bool planar = rings == 1;
  const Pose T_B_L = calib.T_lidar_imu.Inverse();
  const double sr = c.noise_scale * calib.range_noise_sigma;
  const double saz = c.noise_scale * calib.angular_noise_sigmas.x();
  const double sel = c.noise_scale * calib.angular_noise_sigmas.y();
  std::vector<double> elev(rings);
  for (int r = 0; r < rings; ++r) {
    elev[r] =
        planar ? 0.0
               : (c.fov_down_deg + (c.fov_up_deg - c.fov_down_deg) * r / (rings - 1)) * M_PI / 180;
  }
  std::vector<RayHint> ring_hint(rings);
  double u_track =
      scene.spine().ClosestPoint((traj.At(t_start + period * a0 / n_az).T_W_B * T_B_L).p).u;
  for (int a = a0; a < a1; ++a) {
    const double az = 2 * M_PI * a / n_az;
    if (planar && std::abs(std::remainder(az, 2 * M_PI)) > 135.0 * M_PI / 180) continue;
    const double dt = period * a / n_az;
    const Pose T_W_L = traj.At(t_start + dt).T_W_B * T_B_L;
    u_track = scene.spine().ClosestParameterLocal(T_W_L.p, u_track);
    const Eigen::Matrix3d R = T_W_L.R();
    const double s_track = scene.spine().ArcLength(u_track);
    for (int r = 0; r < rings; ++r) {
      ++st->fired;
      // The beam really travels along a jittered direction; the sensor reports the range
      // along its nominal direction.
      const double az_true = az + saz * n01(rng), el_true = elev[r] + sel * n01(rng);
      const Eigen::Vector3d nominal(std::cos(elev[r]) * std::cos(az),
                                    std::cos(elev[r]) * std::sin(az), std::sin(elev[r]));
      const Eigen::Vector3d dir(std::cos(el_true) * std::cos(az_true),
                                std::cos(el_true) * std::sin(az_true), std::sin(el_true));
      RayHint& hint = ring_hint[r];
      hint.u_origin = u_track;
      hint.s_origin = s_track;
      const auto hit = scene.Intersect(T_W_L.p, R * dir, calib.max_range, hint);
      hint.Update(hit);
      if (!hit) {
        ++st->no_hit;
        continue;
      }
      const bool is_wall = hit->material == Material::kWall || hit->material == Material::kCorridor;
      double p_drop = c.base_dropout;
      if (is_wall && hit->wet) p_drop = std::max(p_drop, c.wet_dropout);
      if (is_wall && hit->drain) p_drop = std::max(p_drop, c.drain_dropout);
      if (c.noise_scale > 0 && uni(rng) < p_drop) {
        ++st->dropped;
        continue;
      }
      double range = hit->range;
      if (c.noise_scale > 0 && is_wall && hit->drain && uni(rng) < c.drain_multipath) {
        range *= 1.05 + 0.5 * uni(rng);  // mirror-like reflection off the water film
        ++st->multipath;
      }
      range += sr * n01(rng);
      if (range < calib.min_range || range > calib.max_range) {
        ++st->no_hit;
        continue;
      }
      LidarPoint p;
      p.p = (range * nominal).cast<float>();
      p.ring = static_cast<uint16_t>(r);
      p.t = static_cast<float>(dt);
      // Intensity: strong from tags' white cells and scaffolding, weak from wet steel.
      const double refl = hit->material == Material::kTag        ? (hit->tag_value > 127 ? 200 : 20)
                          : hit->material == Material::kScaffold ? 150
                          : hit->wet                             ? 15
                                                                 : 40;
      p.intensity = static_cast<float>(refl * std::max(0.1, hit->normal.dot(-(R * dir))));
      points->push_back(p);
      ++st->returned;
    }
  }
}

}  // namespace

LidarScan SimulateLidarScan(const Scene& scene, const Trajectory& traj,
                            const LidarCalibration& calib, const LidarSimConfig& c, double t_start,
                            int64_t t_start_ns, uint64_t seed, LidarScanStats* stats, int threads) {
  // The sweep is cut into a fixed number of blocks with their own seeds, so the result is
  // the same for any thread count.
  constexpr int kBlocks = 2;
  const int n_az = static_cast<int>(std::lround(360.0 / c.azimuth_step_deg));
  std::vector<std::vector<LidarPoint>> pts(kBlocks);
  std::vector<LidarScanStats> st(kBlocks);
  auto run = [&](int b) {
    pts[b].reserve(static_cast<size_t>(n_az) * calib.rings / kBlocks + 16);
    SweepBlock(scene, traj, calib, c, t_start, n_az * b / kBlocks, n_az * (b + 1) / kBlocks, n_az,
               seed * 31 + b, &pts[b], &st[b]);
  };
  if (threads > 1) {
    auto job = std::async(std::launch::async, run, 1);
    run(0);
    job.get();
  } else {
    for (int b = 0; b < kBlocks; ++b) run(b);
  }
  LidarScan scan;
  scan.t_ns = t_start_ns;
  LidarScanStats total;
  for (int b = 0; b < kBlocks; ++b) {
    scan.points.insert(scan.points.end(), pts[b].begin(), pts[b].end());
    total.fired += st[b].fired;
    total.returned += st[b].returned;
    total.dropped += st[b].dropped;
    total.multipath += st[b].multipath;
    total.no_hit += st[b].no_hit;
  }
  if (stats) *stats = total;
  return scan;
}

}  // namespace tunnelsam

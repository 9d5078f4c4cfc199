// Spinning and planar lidar simulation against a Scene. Every firing is cast from the pose
// the robot has at that firing's time (points are measured while the robot moves) and
// reported, like a real driver's points, in the lidar frame at that firing's time, with its
// offset t from the scan's start (the estimator de-skews them to the start). Range noise,
// angular jitter, dropouts on the drainage strip and wet patches (and multipath returns
// from the water), max range.
#pragma once

#include <cstdint>
#include <string>

#include "core/io/calibration.h"
#include "core/io/point_cloud.h"
#include "datasets/scene.h"
#include "datasets/trajectory.h"

namespace tunnelsam {

struct LidarSimConfig {
  double azimuth_step_deg = 0.2;               // VLP-16: 0.1-0.4 deg depending on spin rate
  double fov_up_deg = 15, fov_down_deg = -15;  // vertical field of view (rings spread evenly)
  double noise_scale = 1.0;                    // multiplies range and angular noise (0 = exact)
  double base_dropout = 0.01;                  // probability a return is lost anywhere
  double wet_dropout = 0.35;                   // ... on wet patches
  double drain_dropout = 0.6;                  // ... on the drainage strip
  double drain_multipath = 0.15;  // probability of a long (reflected) return on the strip

  bool IsValid(std::string* why) const;
  template <class V>
  void Visit(V& v) {
    v("azimuth_step_deg", azimuth_step_deg, "azimuth step [deg]");
    v("fov_up_deg", fov_up_deg, "upper edge of the vertical field of view [deg]");
    v("fov_down_deg", fov_down_deg, "lower edge of the vertical field of view [deg]");
    v("noise_scale", noise_scale, "multiplies range and angular noise (0 = exact)");
    v("base_dropout", base_dropout, "probability any return is lost");
    v("wet_dropout", wet_dropout, "dropout probability on wet patches");
    v("drain_dropout", drain_dropout, "dropout probability on the drainage strip");
    v("drain_multipath", drain_multipath, "probability of a reflected long return on the strip");
  }
};

struct LidarScanStats {
  size_t fired = 0, returned = 0, dropped = 0, multipath = 0, no_hit = 0;
};

// One revolution starting at t_start [s] (flight time) with period 1 / calib.rate.
// calib.rings = 1 gives a planar (2D) scanner sweeping `azimuth_step_deg` over 360 deg,
// masked to +-135 deg (Hokuyo-like 270 deg field of view).
LidarScan SimulateLidarScan(const Scene& scene, const Trajectory& trajectory,
                            const LidarCalibration& calib, const LidarSimConfig& config,
                            double t_start, int64_t t_start_ns, uint64_t seed,
                            LidarScanStats* stats = nullptr, int threads = 1);

}  // namespace tunnelsam

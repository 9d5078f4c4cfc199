// IMU simulation from a Trajectory: specific force and angular rate in the body (IMU)
// frame, plus white noise and bias random walk with Kalibr's continuous-time densities
// (discrete sigma = density / sqrt(dt) for noise, density * sqrt(dt) for the walk).
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "core/io/calibration.h"
#include "core/io/csv.h"
#include "datasets/trajectory.h"

namespace tunnelsam {

struct ImuSimConfig {
  double noise_scale = 1.0;          // multiplies every noise density (0 = perfect IMU)
  double initial_bias_acc = 0.05;    // sigma of the initial accelerometer bias [m/s^2]
  double initial_bias_gyro = 0.002;  // sigma of the initial gyro bias [rad/s]

  bool IsValid(std::string* why) const {
    if (!(noise_scale >= 0 && initial_bias_acc >= 0 && initial_bias_gyro >= 0)) {
      if (why) *why = "imu: noise_scale and initial bias sigmas must be >= 0";
      return false;
    }
    return true;
  }
  template <class V>
  void Visit(V& v) {
    v("noise_scale", noise_scale, "multiplies all IMU noise densities (0 = perfect)");
    v("initial_bias_acc", initial_bias_acc, "sigma of the initial accelerometer bias [m/s^2]");
    v("initial_bias_gyro", initial_bias_gyro, "sigma of the initial gyro bias [rad/s]");
  }
};

// Calls `sink` for each sample at calib.update_rate over [0, trajectory.duration()] with the
// measurement and the true state (pose, velocity, biases) at that instant. Timestamps are
// t0_ns + round(k / rate * 1e9). Stops and returns the sink's error if it fails.
Status SimulateImu(const Trajectory& trajectory, const ImuCalibration& calib,
                   const ImuSimConfig& config, uint64_t seed, int64_t t0_ns,
                   const std::function<Status(const ImuSample&, const GroundTruthState&)>& sink);

}  // namespace tunnelsam

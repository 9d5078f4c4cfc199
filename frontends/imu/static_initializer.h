// Static initialisation: find a still interval at the start of an IMU stream, take roll
// and pitch from the mean specific force (gravity direction) and the gyro bias from the
// mean rate. Yaw is unobservable (no compass) and set to zero; the accelerometer bias along
// gravity cannot be separated from g and is reported as |mean acc| - g.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/io/csv.h"

namespace tunnelsam {

struct StaticInitConfig {
  double window = 1.0;             // length of the still window tested [s]
  double max_acc_std = 0.05;       // per-axis accelerometer std dev limit [m/s^2]
  double max_gyro_std = 0.01;      // per-axis gyro std dev limit [rad/s]
  double max_gravity_error = 0.5;  // | |mean acc| - g | limit [m/s^2] (wrong units, not still)

  bool IsValid(std::string* why) const {
    if (!(window > 0 && max_acc_std > 0 && max_gyro_std > 0 && max_gravity_error > 0)) {
      if (why) *why = "static init: window and thresholds must be > 0";
      return false;
    }
    return true;
  }
  template <class V>
  void Visit(V& v) {
    v("window", window, "length of the still window [s]");
    v("max_acc_std", max_acc_std, "accelerometer std dev limit while still [m/s^2]");
    v("max_gyro_std", max_gyro_std, "gyro std dev limit while still [rad/s]");
    v("max_gravity_error", max_gravity_error, "limit on | |mean acc| - g | [m/s^2]");
  }
};

struct StaticInitResult {
  int64_t t_begin_ns = 0, t_end_ns = 0;  // the still interval found (extended while still)
  size_t samples = 0;
  Eigen::Vector3d mean_acc = Eigen::Vector3d::Zero();
  Eigen::Vector3d gyro_bias = Eigen::Vector3d::Zero();
  double roll = 0, pitch = 0;                                 // [rad], of R_W_B
  Eigen::Quaterniond q_W_B = Eigen::Quaterniond::Identity();  // yaw = 0
  Eigen::Vector3d acc_std = Eigen::Vector3d::Zero(), gyro_std = Eigen::Vector3d::Zero();
  double gravity_error = 0;  // |mean acc| - g [m/s^2]
};

// Fails with a reason if no still window is found (or the stream is shorter than one).
Status FindStaticInit(const std::vector<ImuSample>& imu, const StaticInitConfig& config,
                      StaticInitResult* out);

// Whether the IMU was still over [t0_ns, t1_ns] by the same test as FindStaticInit (per-axis
// std devs and |mean acc| ~ g; `window` unused). False when fewer than 10 samples cover it.
// `imu` in time order. The zero-velocity detector of the estimator. With `gyro_bias` (a
// current estimate), also the mean rotation rate |mean(gyro) - gyro_bias| must be at most
// `max_rate` [rad/s]: a steady turn has no gyro spread at all, and the std-dev test alone
// passed a multirotor yawing at 7 deg/s while it drifted at 0.15 m/s (seeds 1-4 of the 60 s
// flight had such false stops, at the take-off and at the gate).
bool ImuStillOver(const std::vector<ImuSample>& imu, int64_t t0_ns, int64_t t1_ns,
                  const StaticInitConfig& config, const Eigen::Vector3d* gyro_bias = nullptr,
                  double max_rate = 0);

}  // namespace tunnelsam

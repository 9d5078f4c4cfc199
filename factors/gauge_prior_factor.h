// Gauge prior on one keyframe (DESIGN: "origin and yaw fixed by a prior on the first
// keyframe"): position and yaw about the world vertical only, so that roll and pitch stay
// with gravity and the prior adds no information the sensors cannot give:
//   r = [(p - p0) / sigma_p (3), z . Log(R R0^T) / sigma_yaw (1)].
// Block: pose T_W_B [p, q] (PoseManifold).
#pragma once

#include <ceres/autodiff_cost_function.h>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/geometry/se3.h"
#include "core/geometry/so3.h"

namespace tunnelsam {

class GaugePriorFactor {
 public:
  GaugePriorFactor(const Pose& T0, double sigma_position, double sigma_yaw)
      : p0_(T0.p), q0_inv_(T0.q.conjugate()), w_p_(1 / sigma_position), w_yaw_(1 / sigma_yaw) {}

  template <typename T>
  bool operator()(const T* pose, T* r) const {
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> p(pose);
    const Eigen::Map<const Eigen::Quaternion<T>> q(pose + 3);
    for (int k = 0; k < 3; ++k) r[k] = (p[k] - T(p0_[k])) * T(w_p_);
    const Eigen::Quaternion<T> dq = q * q0_inv_.cast<T>();  // world-frame rotation error
    r[3] = so3::LogQuat(dq)[2] * T(w_yaw_);
    return true;
  }

  static ceres::CostFunction* Create(const Pose& T0, double sigma_position, double sigma_yaw) {
    return new ceres::AutoDiffCostFunction<GaugePriorFactor, 4, 7>(
        new GaugePriorFactor(T0, sigma_position, sigma_yaw));
  }

 private:
  Eigen::Vector3d p0_;
  Eigen::Quaterniond q0_inv_;
  double w_p_, w_yaw_;
};

}  // namespace tunnelsam

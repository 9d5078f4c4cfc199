// Absolute pose prior (issue 7; TagSLAM's body, tag and extrinsic priors): with the error
// e = [Log(R0^T R); R0^T (p - p0)] (GTSAM's Pose3 tangent order [rotation, translation],
// perturbation on the right as in our PoseManifold), r = S e for a 6x6 square-root
// information S (diagonal 1/sigma, or TagSLAM's full R from camera_poses.yaml).
// Block: pose [p, q] (PoseManifold).
#pragma once

#include <ceres/autodiff_cost_function.h>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/geometry/se3.h"
#include "core/geometry/so3.h"

namespace tunnelsam {

class PosePriorFactor {
 public:
  PosePriorFactor(const Pose& T0, const Matrix6d& sqrt_information)
      : p0_(T0.p), q0_inv_(T0.q.conjugate()), S_(sqrt_information) {}

  // Diagonal square-root information from sigmas [rotation (3), translation (3)].
  static Matrix6d SqrtInformation(const Eigen::Vector3d& rotation_sigma,
                                  const Eigen::Vector3d& position_sigma) {
    Vector6d s;
    s << rotation_sigma, position_sigma;
    return s.cwiseInverse().asDiagonal();
  }

  template <typename T>
  bool operator()(const T* pose, T* r) const {
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> p(pose);
    const Eigen::Map<const Eigen::Quaternion<T>> q(pose + 3);
    const Eigen::Quaternion<T> q0i = q0_inv_.cast<T>();
    Eigen::Matrix<T, 6, 1> e;
    e.template head<3>() = so3::LogQuat(Eigen::Quaternion<T>(q0i * q));
    e.template tail<3>() = q0i * (p - p0_.cast<T>());
    Eigen::Map<Eigen::Matrix<T, 6, 1>> res(r);
    res = S_.cast<T>() * e;
    return true;
  }

  static ceres::CostFunction* Create(const Pose& T0, const Matrix6d& sqrt_information) {
    return new ceres::AutoDiffCostFunction<PosePriorFactor, 6, 7>(
        new PosePriorFactor(T0, sqrt_information));
  }

 private:
  Eigen::Vector3d p0_;
  Eigen::Quaterniond q0_inv_;
  Matrix6d S_;
};

}  // namespace tunnelsam

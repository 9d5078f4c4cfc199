// Absolute pose prior (issue 7; TagSLAM's body, tag and extrinsic priors): with the error
// e = [Log(R0^T R); R0^T (p - p0)] (GTSAM's Pose3 tangent order [rotation, translation],
// perturbation on the right as in our PoseManifold), r = S e for a 6x6 square-root
// information S (diagonal 1/sigma, or TagSLAM's full R from camera_poses.yaml).
// Block: pose [p, q] (PoseManifold).
//
// Hand-written Jacobians: in the tangent space de/d[dphi, drho] = diag(Jr^-1(e_rot), R0^T R),
// returned to Ceres as that times PoseManifold's MinusJacobian (Ceres multiplies by the
// PlusJacobian, and MinusJacobian PlusJacobian = I). The autodiff version (Jet<7> through
// the quaternion log) was ~4 % of `tunnelsam tags` on test_13, where every frame's subgraph
// solve holds its known tags by these priors. tests/factors/pose_factors_test.cc checks
// the Jacobians against central differences on the manifold.
#pragma once

#include <ceres/sized_cost_function.h>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/geometry/manifolds.h"
#include "core/geometry/se3.h"
#include "core/geometry/so3.h"

namespace tunnelsam {

class PosePriorFactor final : public ceres::SizedCostFunction<6, 7> {
 public:
  PosePriorFactor(const Pose& T0, const Matrix6d& sqrt_information)
      : p0_(T0.p),
        q0_inv_(T0.q.conjugate()),
        R0t_(T0.q.conjugate().toRotationMatrix()),
        S_(sqrt_information) {}

  // Diagonal square-root information from sigmas [rotation (3), translation (3)].
  static Matrix6d SqrtInformation(const Eigen::Vector3d& rotation_sigma,
                                  const Eigen::Vector3d& position_sigma) {
    Vector6d s;
    s << rotation_sigma, position_sigma;
    return s.cwiseInverse().asDiagonal();
  }

  bool Evaluate(double const* const* x, double* residuals, double** jacobians) const override {
    const Eigen::Map<const Eigen::Vector3d> p(x[0]);
    const Eigen::Map<const Eigen::Quaterniond> q(x[0] + 3);
    const Eigen::Vector3d phi = so3::LogQuat<double>(q0_inv_ * q);
    Vector6d e;
    e.head<3>() = phi;
    e.tail<3>() = R0t_ * (p - p0_);
    Eigen::Map<Vector6d> r(residuals);
    r = S_ * e;
    if (jacobians && jacobians[0]) {
      Matrix6d Jt = Matrix6d::Zero();
      Jt.topLeftCorner<3, 3>() = so3::RightJacobianInverse(phi);
      Jt.bottomRightCorner<3, 3>() = R0t_ * q.toRotationMatrix();
      Eigen::Matrix<double, 6, 7, Eigen::RowMajor> minus;
      PoseManifold().MinusJacobian(x[0], minus.data());
      Eigen::Map<Eigen::Matrix<double, 6, 7, Eigen::RowMajor>> J(jacobians[0]);
      J = S_ * Jt * minus;
    }
    return true;
  }

  static ceres::CostFunction* Create(const Pose& T0, const Matrix6d& sqrt_information) {
    return new PosePriorFactor(T0, sqrt_information);
  }

 private:
  Eigen::Vector3d p0_;
  Eigen::Quaterniond q0_inv_;
  Eigen::Matrix3d R0t_;
  Matrix6d S_;
};

}  // namespace tunnelsam

// Relative pose prior between two poses (issue 7; TagSLAM's odometry, fake odometry and the
// per-frame camera "wiggle"): the measured T_a_b = D against T_a^-1 T_b with the error
// e = [Log(D_R^T R_a^T R_b); D_R^T (R_a^T (p_b - p_a) - D_p)] ([rotation, translation],
// GTSAM's BetweenFactor<Pose3> to first order), r = S e.
// Blocks: pose a, pose b [p, q] (PoseManifold).
//
// Hand-written Jacobians, in the tangent spaces (right perturbations R Exp(dphi), p + R drho;
// E = D_R^T R_a^T R_b, e_rot = Log(E), R_ab = R_a^T R_b, v = R_a^T (p_b - p_a)):
//   de_rot/dphi_b = Jr^-1(e_rot),           de_rot/dphi_a = -Jr^-1(e_rot) R_ab^T,
//   de_pos/drho_b = D_R^T R_ab,             de_pos/drho_a = -D_R^T,
//   de_pos/dphi_a = D_R^T [v]x,             de_pos/dphi_b = 0,
// returned to Ceres times PoseManifold's MinusJacobian (as PosePriorFactor). The autodiff
// version (Jet<14>) was ~5 % of `tunnelsam tags` on test_14 (5178 frames tied by fake
// odometry). tests/factors/pose_factors_test.cc checks them against central differences.
#pragma once

#include <ceres/sized_cost_function.h>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/geometry/manifolds.h"
#include "core/geometry/se3.h"
#include "core/geometry/so3.h"

namespace tunnelsam {

class RelativePoseFactor final : public ceres::SizedCostFunction<6, 7, 7> {
 public:
  RelativePoseFactor(const Pose& T_a_b, const Matrix6d& sqrt_information)
      : dp_(T_a_b.p),
        dq_inv_(T_a_b.q.conjugate()),
        DRt_(T_a_b.q.conjugate().toRotationMatrix()),
        S_(sqrt_information) {}

  bool Evaluate(double const* const* x, double* residuals, double** jacobians) const override {
    const Eigen::Map<const Eigen::Vector3d> pa(x[0]), pb(x[1]);
    const Eigen::Map<const Eigen::Quaterniond> qa(x[0] + 3), qb(x[1] + 3);
    const Eigen::Quaterniond qai = qa.conjugate();
    const Eigen::Vector3d phi = so3::LogQuat<double>(dq_inv_ * (qai * qb));
    const Eigen::Vector3d v = qai * (pb - pa);
    Vector6d e;
    e.head<3>() = phi;
    e.tail<3>() = DRt_ * (v - dp_);
    Eigen::Map<Vector6d> r(residuals);
    r = S_ * e;
    if (!jacobians || (!jacobians[0] && !jacobians[1])) return true;
    const Eigen::Matrix3d Jri = so3::RightJacobianInverse(phi);
    const Eigen::Matrix3d Rab = (qai * qb).toRotationMatrix();
    using RowMajor67 = Eigen::Matrix<double, 6, 7, Eigen::RowMajor>;
    const PoseManifold manifold;
    RowMajor67 minus;
    if (jacobians[0]) {
      Matrix6d Jt = Matrix6d::Zero();
      Jt.topLeftCorner<3, 3>() = -Jri * Rab.transpose();
      Jt.bottomLeftCorner<3, 3>() = DRt_ * so3::Hat<double>(v);
      Jt.bottomRightCorner<3, 3>() = -DRt_;
      manifold.MinusJacobian(x[0], minus.data());
      Eigen::Map<RowMajor67> J(jacobians[0]);
      J = S_ * Jt * minus;
    }
    if (jacobians[1]) {
      Matrix6d Jt = Matrix6d::Zero();
      Jt.topLeftCorner<3, 3>() = Jri;
      Jt.bottomRightCorner<3, 3>() = DRt_ * Rab;
      manifold.MinusJacobian(x[1], minus.data());
      Eigen::Map<RowMajor67> J(jacobians[1]);
      J = S_ * Jt * minus;
    }
    return true;
  }

  static ceres::CostFunction* Create(const Pose& T_a_b, const Matrix6d& sqrt_information) {
    return new RelativePoseFactor(T_a_b, sqrt_information);
  }

 private:
  Eigen::Vector3d dp_;
  Eigen::Quaterniond dq_inv_;
  Eigen::Matrix3d DRt_;
  Matrix6d S_;
};

}  // namespace tunnelsam

// tunnelsam's own Ceres manifolds (Ceres' quaternion and sphere manifolds changed tangent
// conventions between 2.1 and 2.2; ours keep covariances and priors meaning the same).
// All perturbations are on the right (body frame).
#pragma once

#include <ceres/manifold.h>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace tunnelsam {

// d(q * Exp(phi)) / d phi at phi = 0 for a unit quaternion, rows in Eigen's coefficient order
// [x y z w] (the quaternion part of RotationManifold's and PoseManifold's PlusJacobian).
Eigen::Matrix<double, 4, 3, Eigen::RowMajor> QuatPlusJacobian(const Eigen::Quaterniond& q);

// Unit quaternion stored as Eigen coefficients [qx qy qz qw]; x (+) d = x * Exp(d).
// Minus keeps the quaternion sign (angles up to 2 pi) so that Plus(x, Minus(y, x)) == y
// exactly; residuals that need the shortest rotation use so3::LogQuat.
class RotationManifold final : public ceres::Manifold {
 public:
  int AmbientSize() const override { return 4; }
  int TangentSize() const override { return 3; }
  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override;
  bool PlusJacobian(const double* x, double* jacobian) const override;
  bool Minus(const double* y, const double* x, double* y_minus_x) const override;
  bool MinusJacobian(const double* x, double* jacobian) const override;
};

// Pose stored as [px py pz qx qy qz qw] (translation, then Eigen quaternion coefficients);
// tangent [dphi(3), drho(3)] (GTSAM order) with x (+) d = (R Exp(dphi), p + R drho), i.e.
// SO(3) x R^3 with body-frame translation. It agrees with SE(3)'s Exp to first order, so
// tangent covariances compare with GTSAM's Pose3 marginals.
class PoseManifold final : public ceres::Manifold {
 public:
  int AmbientSize() const override { return 7; }
  int TangentSize() const override { return 6; }
  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override;
  bool PlusJacobian(const double* x, double* jacobian) const override;
  bool Minus(const double* y, const double* x, double* y_minus_x) const override;
  bool MinusJacobian(const double* x, double* jacobian) const override;
};

// Unit 3-vector with a 2-dof tangent in the basis s2::TangentBasis(x):
// x (+) d = Exp_x(B(x) d), y (-) x = B(x)^T Log_x(y).
class UnitVectorManifold final : public ceres::Manifold {
 public:
  int AmbientSize() const override { return 3; }
  int TangentSize() const override { return 2; }
  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override;
  bool PlusJacobian(const double* x, double* jacobian) const override;
  bool Minus(const double* y, const double* x, double* y_minus_x) const override;
  bool MinusJacobian(const double* x, double* jacobian) const override;
};

}  // namespace tunnelsam

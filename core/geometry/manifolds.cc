#include "core/geometry/manifolds.h"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/geometry/s2.h"
#include "core/geometry/so3.h"

namespace tunnelsam {
namespace {

using RowMajor43 = Eigen::Matrix<double, 4, 3, Eigen::RowMajor>;
using RowMajor34 = Eigen::Matrix<double, 3, 4, Eigen::RowMajor>;

// d Log(x^-1 * y) / dy at y = x, columns [x y z w].
RowMajor34 QuatMinusJacobian(const Eigen::Quaterniond& x) {
  RowMajor34 J;
  J.leftCols<3>() = 2.0 * (x.w() * Eigen::Matrix3d::Identity() - so3::Hat<double>(x.vec()));
  J.col(3) = -2.0 * x.vec();
  return J;
}

}  // namespace

Eigen::Matrix<double, 4, 3, Eigen::RowMajor> QuatPlusJacobian(const Eigen::Quaterniond& q) {
  RowMajor43 J;
  J.topRows<3>() = 0.5 * (q.w() * Eigen::Matrix3d::Identity() + so3::Hat<double>(q.vec()));
  J.row(3) = -0.5 * q.vec().transpose();
  return J;
}

bool RotationManifold::Plus(const double* x, const double* delta, double* out) const {
  Eigen::Map<const Eigen::Quaterniond> q(x);
  Eigen::Map<const Eigen::Vector3d> d(delta);
  Eigen::Map<Eigen::Quaterniond> r(out);
  r = q * so3::ExpQuat<double>(d);
  return true;
}

bool RotationManifold::PlusJacobian(const double* x, double* jacobian) const {
  Eigen::Map<RowMajor43> m1(jacobian);
  m1 = QuatPlusJacobian(Eigen::Map<const Eigen::Quaterniond>(x));
  return true;
}

bool RotationManifold::Minus(const double* y, const double* x, double* out) const {
  Eigen::Map<const Eigen::Quaterniond> qy(y), qx(x);
  Eigen::Map<Eigen::Vector3d> m2(out);
  m2 = so3::LogQuat<double>(qx.conjugate() * qy, false);
  return true;
}

bool RotationManifold::MinusJacobian(const double* x, double* jacobian) const {
  Eigen::Map<RowMajor34> m3(jacobian);
  m3 = QuatMinusJacobian(Eigen::Map<const Eigen::Quaterniond>(x));
  return true;
}

bool PoseManifold::Plus(const double* x, const double* delta, double* out) const {
  Eigen::Map<const Eigen::Vector3d> p(x), dphi(delta), drho(delta + 3);
  Eigen::Map<const Eigen::Quaterniond> q(x + 3);
  Eigen::Map<Eigen::Vector3d> p_out(out);
  Eigen::Map<Eigen::Quaterniond> q_out(out + 3);
  p_out = p + q * drho;
  q_out = q * so3::ExpQuat<double>(dphi);
  return true;
}

bool PoseManifold::PlusJacobian(const double* x, double* jacobian) const {
  Eigen::Map<const Eigen::Quaterniond> q(x + 3);
  Eigen::Map<Eigen::Matrix<double, 7, 6, Eigen::RowMajor>> J(jacobian);
  J.setZero();
  J.block<3, 3>(0, 3) = q.toRotationMatrix();
  J.block<4, 3>(3, 0) = QuatPlusJacobian(q);
  return true;
}

bool PoseManifold::Minus(const double* y, const double* x, double* out) const {
  Eigen::Map<const Eigen::Vector3d> py(y), px(x);
  Eigen::Map<const Eigen::Quaterniond> qy(y + 3), qx(x + 3);
  Eigen::Map<Eigen::Vector3d> m4(out);
  m4 = so3::LogQuat<double>(qx.conjugate() * qy, false);
  Eigen::Map<Eigen::Vector3d> m5(out + 3);
  m5 = qx.conjugate() * (py - px);
  return true;
}

bool PoseManifold::MinusJacobian(const double* x, double* jacobian) const {
  Eigen::Map<const Eigen::Quaterniond> q(x + 3);
  Eigen::Map<Eigen::Matrix<double, 6, 7, Eigen::RowMajor>> J(jacobian);
  J.setZero();
  J.block<3, 4>(0, 3) = QuatMinusJacobian(q);
  J.block<3, 3>(3, 0) = q.toRotationMatrix().transpose();
  return true;
}

bool UnitVectorManifold::Plus(const double* x, const double* delta, double* out) const {
  Eigen::Map<const Eigen::Vector3d> v(x);
  Eigen::Map<const Eigen::Vector2d> d(delta);
  const Eigen::Vector3d u = v.normalized();
  Eigen::Map<Eigen::Vector3d> m6(out);
  m6 = s2::Exp(u, s2::TangentBasis(u) * d);
  return true;
}

bool UnitVectorManifold::PlusJacobian(const double* x, double* jacobian) const {
  Eigen::Map<const Eigen::Vector3d> v(x);
  Eigen::Map<Eigen::Matrix<double, 3, 2, Eigen::RowMajor>> m7(jacobian);
  m7 = s2::TangentBasis(v);
  return true;
}

bool UnitVectorManifold::Minus(const double* y, const double* x, double* out) const {
  Eigen::Map<const Eigen::Vector3d> vy(y), vx(x);
  Eigen::Map<Eigen::Vector2d> m8(out);
  m8 = s2::TangentBasis(vx).transpose() * s2::Log(vx, vy);
  return true;
}

bool UnitVectorManifold::MinusJacobian(const double* x, double* jacobian) const {
  Eigen::Map<const Eigen::Vector3d> v(x);
  const double n = v.norm();
  // Minus is invariant to the scale of y; at y = x this is B^T (I - u u^T) / |x| = B^T / |x|.
  Eigen::Map<Eigen::Matrix<double, 2, 3, Eigen::RowMajor>> m9(jacobian);
  m9 = s2::TangentBasis(v).transpose() / n;
  return true;
}

}  // namespace tunnelsam

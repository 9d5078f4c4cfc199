// SO(3) and its Lie algebra: hat/vee, Exp/Log (templated so factors can use them with
// ceres::Jet), right/left Jacobians and their inverses (double only).
//
// Conventions: Exp(phi + d) ~= Exp(phi) Exp(Jr(phi) d) ~= Exp(Jl(phi) d) Exp(phi);
// Jl(phi) = Jr(-phi). All functions are stable near 0 (Taylor series) and near pi.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

namespace tunnelsam::so3 {

template <typename T>
Eigen::Matrix<T, 3, 3> Hat(const Eigen::Matrix<T, 3, 1>& v) {
  Eigen::Matrix<T, 3, 3> m;
  m << T(0), -v.z(), v.y(), v.z(), T(0), -v.x(), -v.y(), v.x(), T(0);
  return m;
}

template <typename T>
Eigen::Matrix<T, 3, 1> Vee(const Eigen::Matrix<T, 3, 3>& m) {
  return Eigen::Matrix<T, 3, 1>(m(2, 1), m(0, 2), m(1, 0));
}

// Below this angle the closed forms are replaced by their Taylor series.
constexpr double kSmallAngle = 1e-6;

// Unit quaternion of the rotation vector phi (axis * angle).
template <typename T>
Eigen::Quaternion<T> ExpQuat(const Eigen::Matrix<T, 3, 1>& phi) {
  using std::cos;
  using std::sin;
  using std::sqrt;
  const T theta2 = phi.squaredNorm();
  T real, imag_scale;
  if (theta2 < T(kSmallAngle * kSmallAngle)) {
    real = T(1) - theta2 / T(8);
    imag_scale = T(0.5) - theta2 / T(48);
  } else {
    const T theta = sqrt(theta2);
    real = cos(theta / T(2));
    imag_scale = sin(theta / T(2)) / theta;
  }
  Eigen::Quaternion<T> q(real, imag_scale * phi.x(), imag_scale * phi.y(), imag_scale * phi.z());
  return q;
}

template <typename T>
Eigen::Matrix<T, 3, 3> Exp(const Eigen::Matrix<T, 3, 1>& phi) {
  return ExpQuat(phi).toRotationMatrix();
}

// Rotation vector of q. With shortest=true (default) the result has angle in [0, pi]
// (q and -q give the same answer); with shortest=false the sign of q is kept, giving angles
// in [0, 2pi) so that ExpQuat(LogQuat(q, false)) == q exactly as a 4-vector (the manifold
// invariants need that).
template <typename T>
Eigen::Matrix<T, 3, 1> LogQuat(const Eigen::Quaternion<T>& q_in, bool shortest = true) {
  using std::atan2;
  using std::sqrt;
  Eigen::Quaternion<T> q = q_in;
  if (shortest && q.w() < T(0)) q.coeffs() = -q.coeffs();
  const Eigen::Matrix<T, 3, 1> v = q.vec();
  const T n2 = v.squaredNorm();
  const T w = q.w();
  if (n2 < T(kSmallAngle * kSmallAngle) && w > T(0)) {
    // 2 atan(n/w)/n ~= 2/w (1 - n^2 / (3 w^2))
    return (T(2) / w * (T(1) - n2 / (T(3) * w * w))) * v;
  }
  const T n = sqrt(n2);
  return (T(2) * atan2(n, w) / n) * v;
}

template <typename T>
Eigen::Matrix<T, 3, 1> Log(const Eigen::Matrix<T, 3, 3>& R) {
  return LogQuat(Eigen::Quaternion<T>(R));
}

// Right Jacobian Jr(phi) and its inverse; left ones are Jl(phi) = Jr(-phi).
Eigen::Matrix3d RightJacobian(const Eigen::Vector3d& phi);
Eigen::Matrix3d RightJacobianInverse(const Eigen::Vector3d& phi);
Eigen::Matrix3d LeftJacobian(const Eigen::Vector3d& phi);
Eigen::Matrix3d LeftJacobianInverse(const Eigen::Vector3d& phi);

// Roll-pitch-yaw (Z-Y-X intrinsic: R = Rz(yaw) Ry(pitch) Rx(roll)) and back.
Eigen::Vector3d ToRollPitchYaw(const Eigen::Matrix3d& R);
Eigen::Matrix3d FromRollPitchYaw(const Eigen::Vector3d& rpy);

}  // namespace tunnelsam::so3

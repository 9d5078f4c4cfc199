#include "core/geometry/so3.h"

namespace tunnelsam::so3 {

Eigen::Matrix3d RightJacobian(const Eigen::Vector3d& phi) {
  const double t2 = phi.squaredNorm();
  double a, b;  // Jr = I - a phi^ + b phi^2
  if (t2 < 1e-8) {
    a = 0.5 - t2 / 24.0 + t2 * t2 / 720.0;
    b = 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0;
  } else {
    const double t = std::sqrt(t2);
    a = (1.0 - std::cos(t)) / t2;
    b = (t - std::sin(t)) / (t2 * t);
  }
  const Eigen::Matrix3d W = Hat(phi);
  return Eigen::Matrix3d::Identity() - a * W + b * W * W;
}

Eigen::Matrix3d RightJacobianInverse(const Eigen::Vector3d& phi) {
  const double t2 = phi.squaredNorm();
  double c;  // Jr^-1 = I + 1/2 phi^ + c phi^2
  if (t2 < 1e-8) {
    c = 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0;
  } else {
    // 1/t^2 - (1 + cos t) / (2 t sin t) written with cot(t/2), which stays finite at t = pi.
    const double t = std::sqrt(t2);
    c = 1.0 / t2 - 1.0 / (2.0 * t * std::tan(0.5 * t));
  }
  const Eigen::Matrix3d W = Hat(phi);
  return Eigen::Matrix3d::Identity() + 0.5 * W + c * W * W;
}

Eigen::Matrix3d LeftJacobian(const Eigen::Vector3d& phi) { return RightJacobian(-phi); }
Eigen::Matrix3d LeftJacobianInverse(const Eigen::Vector3d& phi) {
  return RightJacobianInverse(-phi);
}

Eigen::Vector3d ToRollPitchYaw(const Eigen::Matrix3d& R) {
  const double pitch = std::atan2(-R(2, 0), std::hypot(R(0, 0), R(1, 0)));
  const double roll = std::atan2(R(2, 1), R(2, 2));
  const double yaw = std::atan2(R(1, 0), R(0, 0));
  return {roll, pitch, yaw};
}

Eigen::Matrix3d FromRollPitchYaw(const Eigen::Vector3d& rpy) {
  return (Eigen::AngleAxisd(rpy.z(), Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(rpy.y(), Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(rpy.x(), Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

}  // namespace tunnelsam::so3

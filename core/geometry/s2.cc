#include "core/geometry/s2.h"

#include <cmath>

namespace tunnelsam::s2 {

Eigen::Matrix<double, 3, 2> TangentBasis(const Eigen::Vector3d& x_in) {
  const Eigen::Vector3d x = x_in.normalized();
  // Householder H = I - 2 w w^T / w^T w maps e_k to +-x; its other two columns span x's
  // tangent plane. k = argmax |x_k| keeps w far from zero.
  int k;
  x.cwiseAbs().maxCoeff(&k);
  Eigen::Vector3d w = x;
  w[k] += (x[k] >= 0.0 ? 1.0 : -1.0);
  const Eigen::Matrix3d H = Eigen::Matrix3d::Identity() - 2.0 * w * w.transpose() / w.squaredNorm();
  Eigen::Matrix<double, 3, 2> B;
  B.col(0) = H.col((k + 1) % 3);
  B.col(1) = H.col((k + 2) % 3);
  return B;
}

Eigen::Vector3d Exp(const Eigen::Vector3d& x, const Eigen::Vector3d& v) {
  const double n = v.norm();
  if (n < 1e-12) return (x + v).normalized();
  return (std::cos(n) * x + (std::sin(n) / n) * v).normalized();
}

double Angle(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

Eigen::Vector3d Log(const Eigen::Vector3d& x_in, const Eigen::Vector3d& y_in) {
  const Eigen::Vector3d x = x_in.normalized(), y = y_in.normalized();
  const Eigen::Vector3d w = y - x.dot(y) * x;
  const double n = w.norm();
  if (n < 1e-300) return Eigen::Vector3d::Zero();
  return (std::atan2(n, x.dot(y)) / n) * w;
}

Eigen::Quaterniond RotationBetween(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return Eigen::Quaterniond::FromTwoVectors(a, b);
}

}  // namespace tunnelsam::s2

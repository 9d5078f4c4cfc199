#include "core/geometry/se3.h"

#include <Eigen/Geometry>

namespace tunnelsam::se3 {
namespace {

// Barfoot's Q(rho, phi), the off-diagonal block of the SE(3) left Jacobian.
Eigen::Matrix3d QBlock(const Eigen::Vector3d& phi, const Eigen::Vector3d& rho) {
  const double t2 = phi.squaredNorm();
  double c1, c2, c3;
  if (t2 < 1e-6) {
    c1 = 1.0 / 6.0 - t2 / 120.0;
    c2 = 1.0 / 24.0 - t2 / 720.0;
    c3 = 1.0 / 120.0 - t2 / 2520.0;
  } else {
    const double t = std::sqrt(t2);
    const double s = std::sin(t), c = std::cos(t);
    c1 = (t - s) / (t2 * t);
    c2 = (t2 + 2.0 * c - 2.0) / (2.0 * t2 * t2);
    c3 = (2.0 * t - 3.0 * s + t * c) / (2.0 * t2 * t2 * t);
  }
  const Eigen::Matrix3d P = so3::Hat(phi), Rh = so3::Hat(rho);
  const Eigen::Matrix3d PR = P * Rh, RP = Rh * P, PRP = P * Rh * P, PP = P * P;
  return 0.5 * Rh + c1 * (PR + RP + PRP) + c2 * (PP * Rh + RP * P - 3.0 * PRP) +
         c3 * (PRP * P + P * PRP);
}

}  // namespace

Pose Exp(const Vector6d& xi) {
  const Eigen::Vector3d phi = xi.head<3>(), rho = xi.tail<3>();
  return Pose(so3::ExpQuat(phi), so3::LeftJacobian(phi) * rho);
}

Vector6d Log(const Pose& T) {
  Vector6d xi;
  const Eigen::Vector3d phi = so3::LogQuat(T.q);
  xi.head<3>() = phi;
  xi.tail<3>() = so3::LeftJacobianInverse(phi) * T.p;
  return xi;
}

Matrix6d Adjoint(const Pose& T) {
  Matrix6d A = Matrix6d::Zero();
  const Eigen::Matrix3d R = T.R();
  A.topLeftCorner<3, 3>() = R;
  A.bottomRightCorner<3, 3>() = R;
  A.bottomLeftCorner<3, 3>() = so3::Hat(T.p) * R;
  return A;
}

Matrix6d LeftJacobian(const Vector6d& xi) {
  const Eigen::Vector3d phi = xi.head<3>(), rho = xi.tail<3>();
  const Eigen::Matrix3d J = so3::LeftJacobian(phi);
  Matrix6d out = Matrix6d::Zero();
  out.topLeftCorner<3, 3>() = J;
  out.bottomRightCorner<3, 3>() = J;
  out.bottomLeftCorner<3, 3>() = QBlock(phi, rho);
  return out;
}

Matrix6d RightJacobian(const Vector6d& xi) { return LeftJacobian(-xi); }

Matrix6d LeftJacobianInverse(const Vector6d& xi) {
  const Eigen::Vector3d phi = xi.head<3>(), rho = xi.tail<3>();
  const Eigen::Matrix3d Ji = so3::LeftJacobianInverse(phi);
  Matrix6d out = Matrix6d::Zero();
  out.topLeftCorner<3, 3>() = Ji;
  out.bottomRightCorner<3, 3>() = Ji;
  out.bottomLeftCorner<3, 3>() = -Ji * QBlock(phi, rho) * Ji;
  return out;
}

Matrix6d RightJacobianInverse(const Vector6d& xi) { return LeftJacobianInverse(-xi); }

}  // namespace tunnelsam::se3

namespace tunnelsam {

Pose AlignSe3(const std::vector<Eigen::Vector3d>& est, const std::vector<Eigen::Vector3d>& tr) {
  Pose T;
  if (est.size() < 3) return T;
  Eigen::Matrix3Xd a(3, est.size()), b(3, tr.size());
  for (size_t i = 0; i < est.size(); ++i) a.col(i) = est[i], b.col(i) = tr[i];
  const Eigen::Matrix4d M = Eigen::umeyama(a, b, false);
  T.q = Eigen::Quaterniond(Eigen::Matrix3d(M.topLeftCorner<3, 3>())).normalized();
  T.p = M.topRightCorner<3, 1>();
  return T;
}

Pose AlignFourDof(const std::vector<Eigen::Vector3d>& est, const std::vector<Eigen::Vector3d>& tr) {
  // Yaw maximising sum (R_z(psi) a_i) . b_i over centred points: psi = atan2(S_xy - S_yx,
  // S_xx + S_yy) with S = sum a_i b_i^T in the horizontal plane; translation from the means.
  Pose T;
  if (est.empty()) return T;
  Eigen::Vector3d ma = Eigen::Vector3d::Zero(), mb = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < est.size(); ++i) ma += est[i], mb += tr[i];
  ma /= est.size();
  mb /= est.size();
  double sxx = 0, syy = 0, sxy = 0, syx = 0;
  for (size_t i = 0; i < est.size(); ++i) {
    const Eigen::Vector3d a = est[i] - ma, b = tr[i] - mb;
    sxx += a.x() * b.x();
    syy += a.y() * b.y();
    sxy += a.x() * b.y();
    syx += a.y() * b.x();
  }
  const double psi = est.size() >= 2 ? std::atan2(sxy - syx, sxx + syy) : 0.0;
  T.q = Eigen::Quaterniond(Eigen::AngleAxisd(psi, Eigen::Vector3d::UnitZ()));
  T.p = mb - T.q * ma;
  return T;
}

}  // namespace tunnelsam

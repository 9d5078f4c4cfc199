// SE(3): a pose type and the group's Exp/Log with tangent ordered [rotation phi, translation
// rho] (GTSAM's Pose3 order), and the 6x6 left/right Jacobians and inverses (Barfoot,
// "State Estimation for Robotics", eq. 7.83-7.86, reordered to [phi, rho]).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <vector>

#include "core/geometry/so3.h"

namespace tunnelsam {

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;

// T_a_b: maps coordinates in frame b to frame a (p_a = T_a_b * p_b).
struct Pose {
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  Eigen::Vector3d p = Eigen::Vector3d::Zero();

  Pose() = default;
  Pose(const Eigen::Quaterniond& q_in, const Eigen::Vector3d& p_in) : q(q_in), p(p_in) {}
  Pose(const Eigen::Matrix3d& R, const Eigen::Vector3d& p_in) : q(R), p(p_in) {}
  static Pose FromMatrix(const Eigen::Matrix4d& T) {
    return Pose(Eigen::Matrix3d(T.topLeftCorner<3, 3>()), T.topRightCorner<3, 1>());
  }

  Eigen::Matrix3d R() const { return q.toRotationMatrix(); }
  Eigen::Matrix4d Matrix() const {
    Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
    T.topLeftCorner<3, 3>() = R();
    T.topRightCorner<3, 1>() = p;
    return T;
  }
  Pose Inverse() const {
    const Eigen::Quaterniond qi = q.conjugate();
    return Pose(qi, -(qi * p));
  }
  Pose operator*(const Pose& o) const { return Pose(q * o.q, p + q * o.p); }
  Eigen::Vector3d operator*(const Eigen::Vector3d& x) const { return q * x + p; }
};

// The 7-double parameter block layout of PoseManifold: [p, q (x, y, z, w)].
inline Pose PoseFromBlock(const double* x) {
  return Pose(Eigen::Quaterniond(x[6], x[3], x[4], x[5]).normalized(),
              Eigen::Vector3d(x[0], x[1], x[2]));
}
inline void PoseToBlock(const Pose& T, double* x) {
  const Eigen::Quaterniond q = T.q.normalized();
  x[0] = T.p.x(), x[1] = T.p.y(), x[2] = T.p.z();
  x[3] = q.x(), x[4] = q.y(), x[5] = q.z(), x[6] = q.w();
}

namespace se3 {

// Tangent xi = [phi; rho]; Exp(xi) = (Exp(phi), Jl(phi) rho).
Pose Exp(const Vector6d& xi);
Vector6d Log(const Pose& T);

// Adjoint: T Exp(xi) T^-1 = Exp(Ad(T) xi).
Matrix6d Adjoint(const Pose& T);

// Exp(xi + d) ~= Exp(xi) Exp(Jr(xi) d) ~= Exp(Jl(xi) d) Exp(xi); Jr(xi) = Jl(-xi).
Matrix6d LeftJacobian(const Vector6d& xi);
Matrix6d RightJacobian(const Vector6d& xi);
Matrix6d LeftJacobianInverse(const Vector6d& xi);
Matrix6d RightJacobianInverse(const Vector6d& xi);

}  // namespace se3

// Best rigid alignments est -> ref of matched points: SE(3) (Eigen::umeyama; identity with
// fewer than 3 points) and 4-DoF (yaw about z + translation, for gravity-aligned frames;
// closed form; yaw 0 with fewer than 2 points).
Pose AlignSe3(const std::vector<Eigen::Vector3d>& est, const std::vector<Eigen::Vector3d>& ref);
Pose AlignFourDof(const std::vector<Eigen::Vector3d>& est, const std::vector<Eigen::Vector3d>& ref);

}  // namespace tunnelsam

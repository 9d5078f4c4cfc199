// IMU preintegration factor between keyframes i and j (GTSAM's ImuFactor error):
//   R^_j = R_i dR(b),  p^_j = p_i + v_i T + g T^2 / 2 + R_i dp(b),  v^_j = v_i + g T + R_i dv(b)
//   e = [Log(R_j^T R^_j), R_j^T (p^_j - p_j), R_j^T (v^_j - v_j)],   r = U e,  U^T U = Sigma^-1
// with dR(b), dp(b), dv(b) the first-order bias-corrected deltas. Parameter blocks: pose_i
// [px py pz qx qy qz qw] (PoseManifold), v_i (3), bias_i [ba, bg] (6), pose_j, v_j.
#pragma once

#include <ceres/autodiff_cost_function.h>
#include <ceres/sized_cost_function.h>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/common/gravity.h"
#include "core/geometry/so3.h"
#include "core/imu/preintegration.h"

namespace tunnelsam {

class ImuFactor {
 public:
  explicit ImuFactor(const ImuPreintegration& pim)
      : dq_(Eigen::Quaterniond(pim.delta_R()).normalized()),
        dp_(pim.delta_p()),
        dv_(pim.delta_v()),
        JR_bg_(pim.d_R_d_bg()),
        Jp_ba_(pim.d_p_d_ba()),
        Jp_bg_(pim.d_p_d_bg()),
        Jv_ba_(pim.d_v_d_ba()),
        Jv_bg_(pim.d_v_d_bg()),
        ba_lin_(pim.bias_lin().acc),
        bg_lin_(pim.bias_lin().gyro),
        dt_(pim.dt()) {
    // A tiny floor keeps the factor usable for noise-free (simulated) data.
    const Matrix9d info = (pim.covariance() + 1e-18 * Matrix9d::Identity()).inverse();
    sqrt_info_ = info.llt().matrixU();
  }

  template <typename T>
  bool operator()(const T* pose_i, const T* vel_i, const T* bias_i, const T* pose_j, const T* vel_j,
                  T* residual) const {
    using Vec3 = Eigen::Matrix<T, 3, 1>;
    using Quat = Eigen::Quaternion<T>;
    const Eigen::Map<const Vec3> p_i(pose_i), p_j(pose_j), v_i(vel_i), v_j(vel_j);
    const Eigen::Map<const Quat> q_i(pose_i + 3), q_j(pose_j + 3);
    const Eigen::Map<const Vec3> ba(bias_i), bg(bias_i + 3);
    const Vec3 dba = ba - ba_lin_.cast<T>(), dbg = bg - bg_lin_.cast<T>();
    const Quat dq = dq_.cast<T>() * so3::ExpQuat<T>(JR_bg_.cast<T>() * dbg);
    const Vec3 dp = dp_.cast<T>() + Jp_ba_.cast<T>() * dba + Jp_bg_.cast<T>() * dbg;
    const Vec3 dv = dv_.cast<T>() + Jv_ba_.cast<T>() * dba + Jv_bg_.cast<T>() * dbg;
    const Vec3 g = GravityW().cast<T>();
    const T dt(dt_);
    const Quat q_hat = q_i * dq;
    const Vec3 p_hat = p_i + v_i * dt + T(0.5) * g * dt * dt + q_i * dp;
    const Vec3 v_hat = v_i + g * dt + q_i * dv;
    const Quat q_jT = q_j.conjugate();
    Eigen::Matrix<T, 9, 1> e;
    e.template head<3>() = so3::LogQuat<T>(q_jT * q_hat);
    e.template segment<3>(3) = q_jT * (p_hat - p_j);
    e.template tail<3>() = q_jT * (v_hat - v_j);
    Eigen::Map<Eigen::Matrix<T, 9, 1>> r(residual);
    r = sqrt_info_.cast<T>() * e;
    return true;
  }

  // The autodiff version (reference for tests); Create() returns the analytic one, which
  // the benchmark shows is ~10x faster with Jacobians.
  static ceres::CostFunction* CreateAutoDiff(const ImuPreintegration& pim) {
    return new ceres::AutoDiffCostFunction<ImuFactor, 9, 7, 3, 6, 7, 3>(new ImuFactor(pim));
  }
  static ceres::CostFunction* Create(const ImuPreintegration& pim);

 private:
  friend class ImuFactorAnalytic;
  Eigen::Quaterniond dq_;
  Eigen::Vector3d dp_, dv_;
  Eigen::Matrix3d JR_bg_, Jp_ba_, Jp_bg_, Jv_ba_, Jv_bg_;
  Eigen::Vector3d ba_lin_, bg_lin_;
  double dt_;
  Matrix9d sqrt_info_;
};

// The same residual with analytic Jacobians (Forster et al. 2017, Appendix; derivation in
// docs/IMU_PREINTEGRATION.md). Jacobians are formed in the manifolds' tangent spaces
// ([dphi, drho] for poses, right perturbation) and mapped to the ambient parameters with
// the pose manifold's Minus Jacobian, so that J_ambient * PlusJacobian = J_tangent.
class ImuFactorAnalytic final : public ceres::SizedCostFunction<9, 7, 3, 6, 7, 3> {
 public:
  explicit ImuFactorAnalytic(const ImuPreintegration& pim) : f_(pim) {}

  bool Evaluate(double const* const* x, double* residual, double** jacobians) const override {
    using M3 = Eigen::Matrix3d;
    using V3 = Eigen::Vector3d;
    const Eigen::Map<const V3> p_i(x[0]), v_i(x[1]), ba(x[2]), bg(x[2] + 3), p_j(x[3]), v_j(x[4]);
    const Eigen::Map<const Eigen::Quaterniond> q_i(x[0] + 3), q_j(x[3] + 3);
    const V3 dba = ba - f_.ba_lin_, dbg = bg - f_.bg_lin_;
    const V3 phi_b = f_.JR_bg_ * dbg;
    const M3 dR = f_.dq_.toRotationMatrix() * so3::Exp<double>(phi_b);
    const V3 dp = f_.dp_ + f_.Jp_ba_ * dba + f_.Jp_bg_ * dbg;
    const V3 dv = f_.dv_ + f_.Jv_ba_ * dba + f_.Jv_bg_ * dbg;
    const M3 Ri = q_i.toRotationMatrix(), RjT = q_j.toRotationMatrix().transpose();
    const double T = f_.dt_;
    const V3 g = GravityW();
    const M3 E = RjT * Ri * dR;
    Eigen::Matrix<double, 9, 1> e;
    e.head<3>() = so3::Log<double>(E);
    e.segment<3>(3) = RjT * (p_i + v_i * T + 0.5 * g * T * T + Ri * dp - p_j);
    e.tail<3>() = RjT * (v_i + g * T + Ri * dv - v_j);
    Eigen::Map<Eigen::Matrix<double, 9, 1>> r(residual);
    r = f_.sqrt_info_ * e;
    if (!jacobians) return true;
    const M3 Jri = so3::RightJacobianInverse(e.head<3>());
    const M3 RjTRi = RjT * Ri;
    using J96 = Eigen::Matrix<double, 9, 6>;
    using J93 = Eigen::Matrix<double, 9, 3>;
    auto pose_ambient = [&](const J96& Jt, const Eigen::Quaterniond& q, double* out) {
      // Columns for [p, q]: J_rho R^T and J_phi * MinusJacobian of the rotation.
      Eigen::Matrix<double, 3, 4> Mq;
      Mq.leftCols<3>() = 2.0 * (q.w() * M3::Identity() - so3::Hat<double>(q.vec()));
      Mq.col(3) = -2.0 * q.vec();
      Eigen::Map<Eigen::Matrix<double, 9, 7, Eigen::RowMajor>> J(out);
      J.leftCols<3>() = f_.sqrt_info_ * Jt.rightCols<3>() * q.toRotationMatrix().transpose();
      J.rightCols<4>() = f_.sqrt_info_ * Jt.leftCols<3>() * Mq;
    };
    if (jacobians[0]) {  // pose_i: [dphi_i, drho_i]
      J96 Jt = J96::Zero();
      Jt.block<3, 3>(0, 0) = Jri * dR.transpose();
      Jt.block<3, 3>(3, 0) = -RjTRi * so3::Hat(dp);
      Jt.block<3, 3>(6, 0) = -RjTRi * so3::Hat(dv);
      Jt.block<3, 3>(3, 3) = RjTRi;
      pose_ambient(Jt, q_i, jacobians[0]);
    }
    if (jacobians[1]) {  // v_i
      J93 J = J93::Zero();
      J.block<3, 3>(3, 0) = RjT * T;
      J.block<3, 3>(6, 0) = RjT;
      Eigen::Map<Eigen::Matrix<double, 9, 3, Eigen::RowMajor>> Jm(jacobians[1]);
      Jm = f_.sqrt_info_ * J;
    }
    if (jacobians[2]) {  // bias_i [ba, bg]
      J96 J = J96::Zero();
      J.block<3, 3>(0, 3) = Jri * so3::RightJacobian(phi_b) * f_.JR_bg_;
      J.block<3, 3>(3, 0) = RjTRi * f_.Jp_ba_;
      J.block<3, 3>(3, 3) = RjTRi * f_.Jp_bg_;
      J.block<3, 3>(6, 0) = RjTRi * f_.Jv_ba_;
      J.block<3, 3>(6, 3) = RjTRi * f_.Jv_bg_;
      Eigen::Map<Eigen::Matrix<double, 9, 6, Eigen::RowMajor>> Jm(jacobians[2]);
      Jm = f_.sqrt_info_ * J;
    }
    if (jacobians[3]) {  // pose_j
      J96 Jt = J96::Zero();
      Jt.block<3, 3>(0, 0) = -Jri * E.transpose();
      Jt.block<3, 3>(3, 0) = so3::Hat<double>(e.segment<3>(3));
      Jt.block<3, 3>(6, 0) = so3::Hat<double>(e.tail<3>());
      Jt.block<3, 3>(3, 3) = -M3::Identity();
      pose_ambient(Jt, q_j, jacobians[3]);
    }
    if (jacobians[4]) {  // v_j
      J93 J = J93::Zero();
      J.block<3, 3>(6, 0) = -RjT;
      Eigen::Map<Eigen::Matrix<double, 9, 3, Eigen::RowMajor>> Jm(jacobians[4]);
      Jm = f_.sqrt_info_ * J;
    }
    return true;
  }

 private:
  ImuFactor f_;
};

inline ceres::CostFunction* ImuFactor::Create(const ImuPreintegration& pim) {
  return new ImuFactorAnalytic(pim);
}

}  // namespace tunnelsam

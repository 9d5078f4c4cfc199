// IMU preintegration factor between keyframes i and j (GTSAM's ImuFactor error):
//   R^_j = R_i dR(b),  p^_j = p_i + v_i T + g T^2 / 2 + R_i dp(b),  v^_j = v_i + g T + R_i dv(b)
//   e = [Log(R_j^T R^_j), R_j^T (p^_j - p_j), R_j^T (v^_j - v_j)],   r = U e,  U^T U = Sigma^-1
// with dR(b), dp(b), dv(b) the first-order bias-corrected deltas. Parameter blocks: pose_i
// [px py pz qx qy qz qw] (PoseManifold), v_i (3), bias_i [ba, bg] (6), pose_j, v_j.
#pragma once

#include <ceres/autodiff_cost_function.h>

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

  static ceres::CostFunction* Create(const ImuPreintegration& pim) {
    return new ceres::AutoDiffCostFunction<ImuFactor, 9, 7, 3, 6, 7, 3>(new ImuFactor(pim));
  }

 private:
  Eigen::Quaterniond dq_;
  Eigen::Vector3d dp_, dv_;
  Eigen::Matrix3d JR_bg_, Jp_ba_, Jp_bg_, Jv_ba_, Jv_bg_;
  Eigen::Vector3d ba_lin_, bg_lin_;
  double dt_;
  Matrix9d sqrt_info_;
};

}  // namespace tunnelsam

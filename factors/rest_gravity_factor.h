// The accelerometer at rest (factors.rest_gravity): over a still interval the mean specific
// force is gravity seen in the body frame plus the accelerometer bias,
//   r = diag(1/sigma) (f_mean - dR (R_W_B^T g_up) - b_a),
// on the keyframe's pose and bias blocks, with dR = R_W_B(rest)^T R_W_B(keyframe) the
// preintegrated rotation from the still interval's end to the keyframe (usually identity: the
// first keyframe is the first scan after the still interval). The static initialiser takes roll and
// pitch from the same mean, but only as a starting value: without this factor the estimator kept
// nothing of it, and the combination g * tilt + bias along the tube axis — the axial
// acceleration error of a straight featureless tube, where nothing but the IMU measures the
// axial motion — was left to the priors (bias sigma 0.05 m/s^2) until the lidar saw a bend.
// Sigma per axis (the caller's): the white noise averaged over the interval and the bias random
// walk between the interval's mean and the keyframe, in quadrature. Off by default
// (factors.rest_gravity; docs/ESTIMATOR.md, "Measured 2026-12-24 (night)").
#pragma once

#include <ceres/autodiff_cost_function.h>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/common/gravity.h"

namespace tunnelsam {

class RestGravityFactor {
 public:
  RestGravityFactor(const Eigen::Vector3d& f_mean, const Eigen::Matrix3d& dR_rest_kf, double sigma)
      : f_(f_mean), dR_(dR_rest_kf), w_(1.0 / sigma) {}

  // pose [p (3), q xyzw (4)], bias [b_a (3), b_g (3)].
  template <typename T>
  bool operator()(const T* pose, const T* bias, T* r) const {
    const Eigen::Quaternion<T> q(pose[6], pose[3], pose[4], pose[5]);
    const Eigen::Matrix<T, 3, 1> g_up(T(0), T(0), T(kGravity));
    const Eigen::Matrix<T, 3, 1> f_kf = q.conjugate() * g_up;  // gravity in the keyframe's B
    const Eigen::Matrix<T, 3, 1> pred =
        dR_.cast<T>() * f_kf + Eigen::Matrix<T, 3, 1>(bias[0], bias[1], bias[2]);
    for (int k = 0; k < 3; ++k) r[k] = T(w_) * (T(f_[k]) - pred[k]);
    return true;
  }

  static ceres::CostFunction* Create(const Eigen::Vector3d& f_mean,
                                     const Eigen::Matrix3d& dR_rest_kf, double sigma) {
    return new ceres::AutoDiffCostFunction<RestGravityFactor, 3, 7, 6>(
        new RestGravityFactor(f_mean, dR_rest_kf, sigma));
  }

 private:
  Eigen::Vector3d f_;
  Eigen::Matrix3d dR_;  // R_W_B(rest)^T R_W_B(keyframe)
  double w_;
};

}  // namespace tunnelsam

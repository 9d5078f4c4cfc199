// Bias random walk between keyframes i and j over dt seconds:
//   r = diag(1 / (sigma_ba sqrt(dt)), 1 / (sigma_bg sqrt(dt))) (b_j - b_i),   b = [ba, bg].
#pragma once

#include <ceres/autodiff_cost_function.h>

#include <Eigen/Core>
#include <cmath>

#include "core/imu/preintegration.h"

namespace tunnelsam {

class BiasRandomWalkFactor {
 public:
  BiasRandomWalkFactor(double dt, const ImuNoise& noise)
      : w_acc_(1.0 / (noise.acc_walk * std::sqrt(dt))),
        w_gyro_(1.0 / (noise.gyro_walk * std::sqrt(dt))) {}

  template <typename T>
  bool operator()(const T* bias_i, const T* bias_j, T* r) const {
    for (int k = 0; k < 3; ++k) {
      r[k] = T(w_acc_) * (bias_j[k] - bias_i[k]);
      r[3 + k] = T(w_gyro_) * (bias_j[3 + k] - bias_i[3 + k]);
    }
    return true;
  }

  // dt > 0 and positive random walks (checked by the caller's config validation).
  static ceres::CostFunction* Create(double dt, const ImuNoise& noise) {
    return new ceres::AutoDiffCostFunction<BiasRandomWalkFactor, 6, 6, 6>(
        new BiasRandomWalkFactor(dt, noise));
  }

 private:
  double w_acc_, w_gyro_;
};

}  // namespace tunnelsam

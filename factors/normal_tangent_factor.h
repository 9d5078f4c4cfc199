// A surface normal is perpendicular to the spine tangent (thesis C_t, eq. 7.28):
//   r = (R_W_B R_B_L n_L) . t / sigma.
// Blocks: pose T_W_B [p, q] (PoseManifold), knot [r, t, rho] (KnotManifold; only t is used).
#pragma once

#include <ceres/autodiff_cost_function.h>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/geometry/se3.h"

namespace tunnelsam {

class NormalTangentFactor {
 public:
  NormalTangentFactor(const Eigen::Vector3d& n_L, const Pose& T_B_L, double sigma)
      : n_B_((T_B_L.q * n_L).normalized()), inv_sigma_(1.0 / sigma) {}

  template <typename T>
  bool operator()(const T* pose, const T* knot, T* residual) const {
    const Eigen::Map<const Eigen::Quaternion<T>> q(pose + 3);
    const Eigen::Matrix<T, 3, 1> n = q * n_B_.cast<T>();
    const Eigen::Matrix<T, 3, 1> t = Eigen::Matrix<T, 3, 1>(knot[3], knot[4], knot[5]).normalized();
    residual[0] = n.dot(t) * T(inv_sigma_);
    return true;
  }

  static ceres::CostFunction* Create(const Eigen::Vector3d& n_L, const Pose& T_B_L, double sigma) {
    return new ceres::AutoDiffCostFunction<NormalTangentFactor, 1, 7, 7>(
        new NormalTangentFactor(n_L, T_B_L, sigma));
  }

 private:
  Eigen::Vector3d n_B_;
  double inv_sigma_;
};

}  // namespace tunnelsam

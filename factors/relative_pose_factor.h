// Relative pose prior between two poses (issue 7; TagSLAM's odometry, fake odometry and the
// per-frame camera "wiggle"): the measured T_a_b = D against T_a^-1 T_b with the error
// e = [Log(D_R^T R_a^T R_b); D_R^T (R_a^T (p_b - p_a) - D_p)] ([rotation, translation],
// GTSAM's BetweenFactor<Pose3> to first order), r = S e.
// Blocks: pose a, pose b [p, q] (PoseManifold).
#pragma once

#include <ceres/autodiff_cost_function.h>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/geometry/se3.h"
#include "core/geometry/so3.h"

namespace tunnelsam {

class RelativePoseFactor {
 public:
  RelativePoseFactor(const Pose& T_a_b, const Matrix6d& sqrt_information)
      : dp_(T_a_b.p), dq_inv_(T_a_b.q.conjugate()), S_(sqrt_information) {}

  template <typename T>
  bool operator()(const T* a, const T* b, T* r) const {
    using V3 = Eigen::Matrix<T, 3, 1>;
    using Q = Eigen::Quaternion<T>;
    const Eigen::Map<const V3> pa(a), pb(b);
    const Eigen::Map<const Q> qa(a + 3), qb(b + 3);
    const Q qai = qa.conjugate();
    const Q dqi = dq_inv_.cast<T>();
    Eigen::Matrix<T, 6, 1> e;
    e.template head<3>() = so3::LogQuat(Q(dqi * (qai * qb)));
    e.template tail<3>() = dqi * (qai * (pb - pa) - dp_.cast<T>());
    Eigen::Map<Eigen::Matrix<T, 6, 1>> res(r);
    res = S_.cast<T>() * e;
    return true;
  }

  static ceres::CostFunction* Create(const Pose& T_a_b, const Matrix6d& sqrt_information) {
    return new ceres::AutoDiffCostFunction<RelativePoseFactor, 6, 7, 7>(
        new RelativePoseFactor(T_a_b, sqrt_information));
  }

 private:
  Eigen::Vector3d dp_;
  Eigen::Quaterniond dq_inv_;
  Matrix6d S_;
};

}  // namespace tunnelsam

// A lidar point on a flat end wall across the tube (a gate, bulkhead or closed end; DESIGN
// "wall residual"): w = T_W_B T_B_L p_L, r = (n . w - d) / sigma, the wall being the plane
// n . x = d in W. Blocks: pose T_W_B [p, q xyzw] (PoseManifold), wall [n (unit), d]
// (WallManifold: the unit sphere times the line). The one factor in a straight tube that
// measures where the robot is along the axis.
#pragma once

#include <ceres/autodiff_cost_function.h>
#include <ceres/manifold.h>
#include <ceres/product_manifold.h>
#include <ceres/sphere_manifold.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <memory>

#include "core/geometry/se3.h"

namespace tunnelsam {

using WallManifold = ceres::ProductManifold<ceres::SphereManifold<3>, ceres::EuclideanManifold<1>>;

class WallPointFactor {
 public:
  WallPointFactor(const Eigen::Vector3d& p_L, const Pose& T_B_L, double sigma)
      : p_B_(T_B_L * p_L), inv_sigma_(1.0 / sigma) {}

  template <typename T>
  bool operator()(const T* pose, const T* wall, T* residual) const {
    using Vec3 = Eigen::Matrix<T, 3, 1>;
    const Eigen::Map<const Vec3> p(pose);
    const Eigen::Map<const Eigen::Quaternion<T>> q(pose + 3);
    const Vec3 w = q * p_B_.cast<T>() + p;
    const Vec3 n = Vec3(wall[0], wall[1], wall[2]).normalized();
    residual[0] = (n.dot(w) - wall[3]) * T(inv_sigma_);
    return true;
  }

  // sigma: the point's standard deviation along the wall normal [m] (> 0).
  static ceres::CostFunction* Create(const Eigen::Vector3d& p_L, const Pose& T_B_L, double sigma) {
    return new ceres::AutoDiffCostFunction<WallPointFactor, 1, 7, 4>(
        new WallPointFactor(p_L, T_B_L, sigma));
  }

 private:
  Eigen::Vector3d p_B_;
  double inv_sigma_;
};

}  // namespace tunnelsam

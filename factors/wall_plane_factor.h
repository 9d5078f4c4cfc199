// All inlier points of one end wall in one lidar scan (a gate, bulkhead or closed end across
// the tube; DESIGN "wall residual"), compressed exactly into three residuals on (keyframe
// pose, wall). The wall is the plane n . x = d in W; for a point p_B (body frame) with weight
// w_i = 1 / sigma_i^2 (sigma_i along the normal) the point residual is a . p_B + c with
// a = R_WB^T n (the normal in the body frame, unit) and c = n . p_WB - d. Over the scan's
// points, with W = sum w_i, m = sum w_i p_i / W and C = sum w_i (p_i - m)(p_i - m)^T,
//   sum w_i (a . p_i + c)^2 = W (a . m + c)^2 + a^T C a,
// and for a unit a, a^T C a = l_3 + sum_{k=1,2} (l_k - l_3) (a . v_k)^2 (C's eigenpairs, l_3
// the smallest: v_3 the measured normal). So the residuals
//   r_0 = sqrt(W) (a . m + c),  r_k = sqrt(l_k - l_3) (a . v_k), k = 1, 2
// have the cost of all the point residuals less the constant l_3 (the points' scatter about
// their own plane): every inlier counts at the price of three residuals, and a robust loss
// acts on the scan's wall as a whole (chi-square with 3 degrees of freedom) instead of on
// single RANSAC inliers. Ceres has no such reduction; it is the plane's sufficient statistic.
// Blocks: pose T_W_B [p, q xyzw] (PoseManifold), wall [n, d] (WallManifold: the unit sphere
// times the line). In a straight tube it is the one factor that measures where the robot is
// along the axis.
#pragma once

#include <ceres/autodiff_cost_function.h>
#include <ceres/manifold.h>
#include <ceres/product_manifold.h>
#include <ceres/sphere_manifold.h>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include "core/geometry/se3.h"

namespace tunnelsam {

using WallManifold = ceres::ProductManifold<ceres::SphereManifold<3>, ceres::EuclideanManifold<1>>;

// The compressed scan: what WallPlaneFactor needs of the points (body frame).
struct WallScanStatistic {
  int points = 0;
  double sqrt_weight = 0;                              // sqrt(W) [1/m]
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();  // m [m]
  Eigen::Matrix<double, 2, 3> tilt =
      Eigen::Matrix<double, 2, 3>::Zero();  // rows sqrt(l_k - l_3) v_k

  // From points p_B with their sigmas along the normal (> 0, finite; others are skipped).
  // Fewer than 3 usable points: points = 0 (no statistic).
  static WallScanStatistic FromPoints(const std::vector<Eigen::Vector3d>& p_B,
                                      const std::vector<double>& sigma) {
    std::vector<std::pair<Eigen::Vector3d, double>> pw;  // usable points and their weights
    for (size_t i = 0; i < p_B.size() && i < sigma.size(); ++i) {
      if (sigma[i] > 0 && std::isfinite(sigma[i]) && p_B[i].allFinite()) {
        pw.emplace_back(p_B[i], 1 / (sigma[i] * sigma[i]));
      }
    }
    WallScanStatistic s;
    if (pw.size() < 3) return s;
    double W = 0;
    Eigen::Vector3d m = Eigen::Vector3d::Zero();
    for (const auto& [p, w] : pw) W += w, m += w * p;
    m /= W;
    Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
    for (const auto& [p, w] : pw) C += w * (p - m) * (p - m).transpose();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);  // ascending eigenvalues
    const Eigen::Vector3d l = es.eigenvalues();
    s.points = static_cast<int>(pw.size());
    s.sqrt_weight = std::sqrt(W);
    s.centroid = m;
    for (int k = 0; k < 2; ++k) {
      s.tilt.row(k) =
          std::sqrt(std::max(0.0, l(2 - k) - l(0))) * es.eigenvectors().col(2 - k).transpose();
    }
    return s;
  }
};

class WallPlaneFactor {
 public:
  explicit WallPlaneFactor(const WallScanStatistic& s) : s_(s) {}

  template <typename T>
  bool operator()(const T* pose, const T* wall, T* residual) const {
    using Vec3 = Eigen::Matrix<T, 3, 1>;
    const Eigen::Map<const Vec3> p(pose);
    const Eigen::Map<const Eigen::Quaternion<T>> q(pose + 3);
    const Vec3 n = Vec3(wall[0], wall[1], wall[2]).normalized();
    const Vec3 a = q.conjugate() * n;
    residual[0] = T(s_.sqrt_weight) * (a.dot(s_.centroid.cast<T>()) + n.dot(p) - wall[3]);
    const Eigen::Matrix<T, 2, 1> r = s_.tilt.cast<T>() * a;
    residual[1] = r(0);
    residual[2] = r(1);
    return true;
  }

  static ceres::CostFunction* Create(const WallScanStatistic& s) {
    return new ceres::AutoDiffCostFunction<WallPlaneFactor, 3, 7, 4>(new WallPlaneFactor(s));
  }

 private:
  WallScanStatistic s_;
};

}  // namespace tunnelsam

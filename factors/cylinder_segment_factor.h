// The cylinder residuals of one keyframe's points on one chain segment as one Ceres residual
// block: row i is CylinderPointFactor's residual of point i with its robust loss applied
// inside, plus one last row that makes the block's cost exact. Blocks: pose T_W_B, knot a,
// knot b (as CylinderPointFactor).
//
// Why one block per (keyframe, segment) and not per point: a window solve holds ~640 cylinder
// points, and Ceres' per-block bookkeeping (a virtual Evaluate, the loss, the manifold
// projection of each 1x7 Jacobian, six 1x6 products per row in J^T J, the symbolic structure
// rebuilt every Solve) cost more than the residuals themselves. A block of n rows pays these
// once.
//
// The loss inside the block reproduces Ceres' per-block loss exactly for one-row blocks
// (factors/robust_correction.h): row i carries the corrected residual sqrt(rho'_i) r_i and
// Jacobian sqrt(rho'_i) J_i (for the concave losses we offer, rho'' <= 0; the general Triggs
// correction is applied where rho'' > 0), so J^T J and J^T r, hence every Gauss-Newton step,
// equal the per-point blocks'. The cost 0.5 sum rho(r_i^2) differs from 0.5 sum (corrected
// r_i)^2; the last row, sqrt(sum rho_i - sum corrected r_i^2) with a zero Jacobian, restores
// it without touching J^T J or J^T r (for a concave rho, rho(s) >= s rho'(s), so the
// difference is not negative).
#pragma once

#include <ceres/cost_function.h>
#include <ceres/loss_function.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>

#include "factors/cylinder_point_factor.h"
#include "factors/robust_correction.h"

namespace tunnelsam {

class CylinderSegmentFactor final : public ceres::CostFunction {
 public:
  // T_B_L: the lidar in the body frame; the loss (may be null) is owned.
  CylinderSegmentFactor(const Pose& T_B_L, ceres::LossFunction* loss) : T_B_L_(T_B_L), loss_(loss) {
    mutable_parameter_block_sizes()->assign({7, 7, 7});
    set_num_residuals(1);
  }

  // One more point: p_L in the lidar frame, sigma along the tunnel normal [m].
  void AddPoint(const Eigen::Vector3d& p_L, double sigma) {
    points_.push_back({T_B_L_ * p_L, 1.0 / sigma});
    set_num_residuals(static_cast<int>(points_.size()) + 1);
  }
  int num_points() const { return static_cast<int>(points_.size()); }

  // Makes the block blind to moving the pose and both knots (their positions, world) along
  // the directions the symmetric projector P removes, from their values x0 now: each
  // position p is seen as p0 + P (p - p0), so residuals and Jacobians (J P) stay one
  // consistent function and those directions carry no information from this block
  // (FactorsConfig::cylinder_degenerate_sigma). The same directions for the knots keep it
  // blind to moving the pose and its knots together, as the unprojected block is.
  void SetPositionProjector(const Eigen::Matrix3d& P, const double* pose, const double* knot_a,
                            const double* knot_b) {
    projector_ = P;
    anchor_[0] = Eigen::Vector3d(pose[0], pose[1], pose[2]);
    anchor_[1] = Eigen::Vector3d(knot_a[0], knot_a[1], knot_a[2]);
    anchor_[2] = Eigen::Vector3d(knot_b[0], knot_b[1], knot_b[2]);
    project_ = true;
  }

  bool Evaluate(double const* const* x_in, double* residuals, double** jacobians) const override {
    const int n = num_points();
    double projected[3][7];
    const double* x[3] = {x_in[0], x_in[1], x_in[2]};
    if (project_) {
      for (int k = 0; k < 3; ++k) {
        std::copy(x_in[k], x_in[k] + 7, projected[k]);
        const Eigen::Map<const Eigen::Vector3d> p(x_in[k]);
        Eigen::Map<Eigen::Vector3d> q(projected[k]);
        q = anchor_[k] + projector_ * (p - anchor_[k]);
        x[k] = projected[k];
      }
    }
    const bool need_knots = jacobians && (jacobians[1] || jacobians[2]);
    Eigen::Vector3d P[4];  // shared by every point of the block
    Eigen::Matrix<double, 3, 12> dP[4];
    CylinderPointFactor::ControlPoints(x[1], x[2], need_knots, P, dP);
    double cost_gap = 0;  // sum rho_i - sum (corrected r_i)^2
    for (int i = 0; i < n; ++i) {
      double* row[3] = {nullptr, nullptr, nullptr};
      if (jacobians) {
        for (int k = 0; k < 3; ++k) row[k] = jacobians[k] ? jacobians[k] + 7 * i : nullptr;
      }
      CylinderPointFactor::EvaluatePoint(points_[i].p_B, points_[i].inv_sigma, P, dP, x,
                                         residuals + i, jacobians ? row : nullptr);
      if (project_ && jacobians) {
        for (int k = 0; k < 3; ++k) {
          if (!row[k]) continue;
          Eigen::Map<Eigen::RowVector3d> jp(row[k]);
          jp = jp * projector_;
        }
      }
      if (!loss_) continue;
      const double r = residuals[i];
      const RobustCorrection c = CorrectionFor(*loss_, r * r);
      // One row: J - (alpha / r^2) r r J = (1 - alpha) J.
      const double jacobian_scale = c.sqrt_rho1 * (1 - c.alpha);
      residuals[i] = c.residual_scale * r;
      cost_gap += c.rho - residuals[i] * residuals[i];
      if (jacobians) {
        for (int k = 0; k < 3; ++k) {
          if (!row[k]) continue;
          for (int c = 0; c < 7; ++c) row[k][c] *= jacobian_scale;
        }
      }
    }
    residuals[n] = std::sqrt(std::max(cost_gap, 0.0));
    if (jacobians) {
      for (int k = 0; k < 3; ++k) {
        if (jacobians[k]) std::fill(jacobians[k] + 7 * n, jacobians[k] + 7 * (n + 1), 0.0);
      }
    }
    return true;
  }

 private:
  Pose T_B_L_;
  std::unique_ptr<ceres::LossFunction> loss_;
  struct Point {
    Eigen::Vector3d p_B;  // T_B_L p_L
    double inv_sigma;
  };
  std::vector<Point> points_;
  Eigen::Matrix3d projector_ = Eigen::Matrix3d::Identity();
  Eigen::Vector3d anchor_[3];  // pose, knot a, knot b positions when the projector was set
  bool project_ = false;
};

}  // namespace tunnelsam

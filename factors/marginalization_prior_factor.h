// The dense prior left by marginalisation (solvers/marginalizer.h):
//   r = r0 + J [x_1 (-) x0_1; ...; x_n (-) x0_n],
// a linear residual in the tangent-space differences of the kept blocks from their
// linearisation points x0. J and r0 are fixed when the prior is made (first-estimate
// Jacobians): the prior's information H = J^T J stays what the marginalised factors had at
// x0, so it cannot gain information along directions they could not see.
//
// Ceres wants Jacobians with respect to the ambient parameters and multiplies them by the
// manifold's PlusJacobian. We return J_i D_i MinusJacobian(x_i), D_i = d[(x_i (+) d) (-) x0_i]/dd
// at d = 0, so Ceres' product is J_i D_i exactly (MinusJacobian PlusJacobian = I). D_i is the
// identity at x_i = x0_i and for Euclidean blocks; elsewhere it is differentiated
// numerically (central differences on the manifold: generic for every manifold we use, and
// the prior sits on a few blocks of a window, so the cost is negligible).
#pragma once

#include <ceres/cost_function.h>
#include <ceres/manifold.h>

#include <Eigen/Core>
#include <vector>

namespace tunnelsam {

struct PriorBlockInfo {
  int ambient = 0, tangent = 0;
  const ceres::Manifold* manifold = nullptr;  // null: Euclidean; not owned
  std::vector<double> x0;                     // linearisation point (ambient)
};

class MarginalizationPriorFactor final : public ceres::CostFunction {
 public:
  MarginalizationPriorFactor(std::vector<PriorBlockInfo> blocks, Eigen::MatrixXd J,
                             Eigen::VectorXd r0)
      : blocks_(std::move(blocks)), J_(std::move(J)), r0_(std::move(r0)) {
    for (const PriorBlockInfo& b : blocks_) {
      mutable_parameter_block_sizes()->push_back(b.ambient);
      offsets_.push_back(tangent_size_);
      tangent_size_ += b.tangent;
    }
    set_num_residuals(static_cast<int>(J_.rows()));
  }

  bool Evaluate(double const* const* x, double* residuals, double** jacobians) const override {
    Eigen::VectorXd dx(tangent_size_);
    for (size_t i = 0; i < blocks_.size(); ++i) {
      const PriorBlockInfo& b = blocks_[i];
      if (!Minus(b, x[i], b.x0.data(), dx.data() + offsets_[i])) return false;
    }
    Eigen::Map<Eigen::VectorXd> r(residuals, num_residuals());
    r = r0_ + J_ * dx;
    if (!jacobians) return true;
    for (size_t i = 0; i < blocks_.size(); ++i) {
      if (!jacobians[i]) continue;
      const PriorBlockInfo& b = blocks_[i];
      Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> Ji(
          jacobians[i], num_residuals(), b.ambient);
      const auto Jt = J_.middleCols(offsets_[i], b.tangent);
      if (!b.manifold) {
        Ji = Jt;
        continue;
      }
      Eigen::MatrixXd D(b.tangent, b.tangent);
      if (!TangentDerivative(b, x[i], &D)) return false;
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> M(b.tangent,
                                                                               b.ambient);
      if (!b.manifold->MinusJacobian(x[i], M.data())) return false;
      Ji = Jt * D * M;
    }
    return true;
  }

  // A copy for another problem (each ceres::Problem owns its cost functions).
  MarginalizationPriorFactor* Clone() const {
    return new MarginalizationPriorFactor(blocks_, J_, r0_);
  }
  const std::vector<PriorBlockInfo>& blocks() const { return blocks_; }
  const Eigen::MatrixXd& J() const { return J_; }
  const Eigen::VectorXd& r0() const { return r0_; }

 private:
  static bool Minus(const PriorBlockInfo& b, const double* y, const double* x, double* d) {
    if (b.manifold) return b.manifold->Minus(y, x, d);
    for (int k = 0; k < b.ambient; ++k) d[k] = y[k] - x[k];
    return true;
  }
  static bool TangentDerivative(const PriorBlockInfo& b, const double* x, Eigen::MatrixXd* D) {
    constexpr double h = 1e-6;
    std::vector<double> xp(b.ambient), xm(b.ambient), delta(b.tangent, 0.0);
    Eigen::VectorXd dp(b.tangent), dm(b.tangent);
    for (int k = 0; k < b.tangent; ++k) {
      delta[k] = h;
      if (!b.manifold->Plus(x, delta.data(), xp.data())) return false;
      delta[k] = -h;
      if (!b.manifold->Plus(x, delta.data(), xm.data())) return false;
      delta[k] = 0;
      if (!b.manifold->Minus(xp.data(), b.x0.data(), dp.data()) ||
          !b.manifold->Minus(xm.data(), b.x0.data(), dm.data())) {
        return false;
      }
      D->col(k) = (dp - dm) / (2 * h);
    }
    return true;
  }

  std::vector<PriorBlockInfo> blocks_;
  std::vector<int> offsets_;
  int tangent_size_ = 0;
  Eigen::MatrixXd J_;
  Eigen::VectorXd r0_;
};

}  // namespace tunnelsam

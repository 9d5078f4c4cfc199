// Marginalisation by the Schur complement (OKVIS / VINS-Mono style), as a FactorSink: the
// window hands it the residual blocks that touch the blocks it drops (the oldest keyframe,
// knots no longer seen, the previous prior), registers the variable blocks, and gets a
// dense MarginalizationPriorFactor on the kept blocks those residuals reach.
//
// Linearisation at the blocks' current values, in their tangent spaces (J_ambient x
// PlusJacobian); robust losses are applied the way Ceres' solver does (the residual and
// Jacobian rescaled by rho' and rho'' — its internal Corrector, re-implemented here since
// Ceres does not export it). H = sum J^T J, g = sum J^T r; the dropped blocks m are
// eliminated with a pseudo-inverse (in Jacobi-scaled form, eigenvalues below
// `relative_eps` x the largest treated as zero, so a rank-deficient dropped block cannot
// inject information):
//   H* = H_kk - H_km H_mm^+ H_mk,   g* = g_k - H_km H_mm^+ g_m,
// and H* = J^T J from a rank-revealing Cholesky factorisation (complete pivoting, LAPACK
// dpstrf) of the Jacobi-scaled H*, stopped where the remaining Schur-complement diagonal
// falls below `relative_eps` x its trace: the directions below that are left out.
// Blocks that residuals use but nobody registered are constants (a frozen map).
#pragma once

#include <Eigen/Core>
#include <map>
#include <memory>
#include <vector>

#include "core/common/status.h"
#include "factors/marginalization_prior_factor.h"
#include "solvers/factor_builder.h"

namespace tunnelsam {

struct MarginalizationReport {
  int residual_blocks = 0, ignored_blocks = 0;  // ignored: touched no dropped block
  int dropped_dim = 0, kept_dim = 0, rank = 0;  // tangent dimensions; rank of H*
  double max_pivot = 0, min_kept_pivot = 0;     // first and last kept L_ii^2, Jacobi-scaled
};

class Marginalizer final : public FactorSink {
 public:
  explicit Marginalizer(double relative_eps = 1e-12) : eps_(relative_eps) {}
  ~Marginalizer() override;

  // A variable block; `drop` marks it for elimination.
  void AddBlock(double* block, int ambient, const ceres::Manifold* manifold, bool drop);
  void Add(ceres::CostFunction* cost, ceres::LossFunction* loss,
           const std::vector<double*>& blocks) override;

  // The prior on the kept blocks (in `prior_blocks`' order) or a null prior when no kept
  // block is connected to a dropped one. Fails if a residual cannot be evaluated.
  Status Compute(std::unique_ptr<MarginalizationPriorFactor>* prior,
                 std::vector<double*>* prior_blocks, MarginalizationReport* report);

  // After Compute: H* and g* of the kept blocks (tangent space), for tests and diagnostics.
  const Eigen::MatrixXd& kept_information() const { return H_kept_; }
  const Eigen::VectorXd& kept_gradient() const { return g_kept_; }

 private:
  struct Block {
    int ambient = 0, tangent = 0;
    const ceres::Manifold* manifold = nullptr;
    bool drop = false;
    int offset = -1;  // in the assembled system
  };
  struct Residual {
    std::unique_ptr<ceres::CostFunction> cost;
    std::unique_ptr<ceres::LossFunction> loss;
    std::vector<double*> blocks;
  };
  double eps_;
  std::map<double*, Block> blocks_;
  std::vector<Residual> residuals_;
  Eigen::MatrixXd H_kept_;
  Eigen::VectorXd g_kept_;
};

}  // namespace tunnelsam

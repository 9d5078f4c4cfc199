#include "solvers/marginalizer.h"

#include <ceres/ceres.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <cstddef>

#include "factors/robust_correction.h"

// LAPACK (Fortran; gfortran's hidden length of the character argument last).
extern "C" void dpstrf_(const char* uplo, const int* n, double* a, const int* lda, int* piv,
                        int* rank, const double* tol, double* work, int* info, size_t uplo_len);

namespace tunnelsam {

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

Marginalizer::~Marginalizer() = default;

void Marginalizer::AddBlock(double* block, int ambient, const ceres::Manifold* manifold,
                            bool drop) {
  Block& b = blocks_[block];
  b.ambient = ambient;
  b.tangent = manifold ? manifold->TangentSize() : ambient;
  b.manifold = manifold;
  b.drop = b.drop || drop;
}

void Marginalizer::Add(ceres::CostFunction* cost, ceres::LossFunction* loss,
                       const std::vector<double*>& blocks) {
  Residual r;
  r.cost.reset(cost);
  r.loss.reset(loss);
  r.blocks = blocks;
  residuals_.push_back(std::move(r));
}

namespace {

// The robust-loss correction of a whole block (factors/robust_correction.h).
void ApplyLoss(const ceres::LossFunction* loss, Eigen::VectorXd* r,
               std::vector<RowMatrix>* jacobians) {
  if (!loss) return;
  const double sq = r->squaredNorm();
  const RobustCorrection c = CorrectionFor(*loss, sq);
  for (RowMatrix& J : *jacobians) {
    if (sq > 0 && c.alpha != 0) {
      J = c.sqrt_rho1 * (J - (c.alpha / sq) * (*r) * (r->transpose() * J));
    } else {
      J *= c.sqrt_rho1;
    }
  }
  *r *= c.residual_scale;
}

struct Scaled {
  Eigen::VectorXd d_inv;  // 1 / sqrt(diag A) (1 where the diagonal is zero)
  Eigen::VectorXd values;
  Eigen::MatrixXd vectors;
};

Scaled ScaledEigen(const Eigen::MatrixXd& A) {
  Scaled s;
  const int n = static_cast<int>(A.rows());
  s.d_inv = Eigen::VectorXd::Ones(n);
  for (int i = 0; i < n; ++i) {
    if (A(i, i) > 0) s.d_inv[i] = 1 / std::sqrt(A(i, i));
  }
  if (n == 0) {
    s.values = Eigen::VectorXd::Zero(0);
    return s;
  }
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(s.d_inv.asDiagonal() * A *
                                                    s.d_inv.asDiagonal());
  s.values = es.eigenvalues();
  s.vectors = es.eigenvectors();
  return s;
}

}  // namespace

Status Marginalizer::Compute(std::unique_ptr<MarginalizationPriorFactor>* prior,
                             std::vector<double*>* prior_blocks, MarginalizationReport* report) {
  prior->reset();
  prior_blocks->clear();
  MarginalizationReport rep;
  // Residuals that reach a dropped block; the kept blocks they connect.
  std::vector<const Residual*> used;
  for (const Residual& r : residuals_) {
    bool touches = false;
    for (double* b : r.blocks) {
      auto it = blocks_.find(b);
      touches = touches || (it != blocks_.end() && it->second.drop);
    }
    if (touches) {
      used.push_back(&r);
    } else {
      ++rep.ignored_blocks;
    }
  }
  rep.residual_blocks = static_cast<int>(used.size());
  std::vector<double*> order;
  for (auto& [ptr, b] : blocks_) b.offset = -1;
  int m = 0, n = 0;
  for (int pass = 0; pass < 2; ++pass) {  // dropped blocks first, then the kept ones
    for (const Residual* r : used) {
      for (double* ptr : r->blocks) {
        auto it = blocks_.find(ptr);
        if (it == blocks_.end() || it->second.offset >= 0 || it->second.drop != (pass == 0)) {
          continue;
        }
        it->second.offset = m + n;
        (pass == 0 ? m : n) += it->second.tangent;
        if (pass == 1) order.push_back(ptr);
      }
    }
  }
  rep.dropped_dim = m;
  rep.kept_dim = n;
  const int N = m + n;
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(N, N);
  Eigen::VectorXd g = Eigen::VectorXd::Zero(N);
  for (const Residual* res : used) {
    const ceres::CostFunction& cost = *res->cost;
    const int nr = cost.num_residuals();
    const std::vector<int32_t>& sizes = cost.parameter_block_sizes();
    Eigen::VectorXd r(nr);
    std::vector<RowMatrix> Ja(sizes.size());
    std::vector<double*> jptr(sizes.size());
    for (size_t i = 0; i < sizes.size(); ++i) {
      Ja[i].resize(nr, sizes[i]);
      jptr[i] = Ja[i].data();
    }
    if (!cost.Evaluate(res->blocks.data(), r.data(), jptr.data()) || !r.allFinite()) {
      return Status::Error("marginalisation: a residual block failed to evaluate");
    }
    ApplyLoss(res->loss.get(), &r, &Ja);
    // Tangent-space Jacobians of the variable blocks side by side (Jc), then one product
    // Jc^T Jc scattered into H by blocks: the previous prior's residual reaches ~25 blocks,
    // and one product per pair of them (625 small GEMMs) cost more than the arithmetic.
    std::vector<const Block*> var(sizes.size(), nullptr);  // null: a constant
    std::vector<int> at(sizes.size(), 0);                  // column offset in Jc
    int width = 0;
    for (size_t i = 0; i < sizes.size(); ++i) {
      auto it = blocks_.find(res->blocks[i]);
      if (it == blocks_.end()) continue;
      var[i] = &it->second;
      at[i] = width;
      width += it->second.tangent;
    }
    Eigen::MatrixXd Jc(nr, width);
    for (size_t i = 0; i < sizes.size(); ++i) {
      if (!var[i]) continue;
      const Block& b = *var[i];
      if (b.manifold) {
        RowMatrix P(b.ambient, b.tangent);
        b.manifold->PlusJacobian(res->blocks[i], P.data());
        Jc.middleCols(at[i], b.tangent).noalias() = Ja[i] * P;
      } else {
        Jc.middleCols(at[i], b.tangent) = Ja[i];
      }
    }
    Eigen::MatrixXd Hc = Eigen::MatrixXd::Zero(width, width);
    Hc.selfadjointView<Eigen::Lower>().rankUpdate(Jc.transpose());
    const Eigen::MatrixXd Hf = Hc.selfadjointView<Eigen::Lower>();
    const Eigen::VectorXd gc = Jc.transpose() * r;
    for (size_t i = 0; i < sizes.size(); ++i) {
      if (!var[i]) continue;
      const int oi = var[i]->offset, wi = var[i]->tangent;
      g.segment(oi, wi) += gc.segment(at[i], wi);
      for (size_t j = 0; j < sizes.size(); ++j) {
        if (!var[j]) continue;
        H.block(oi, var[j]->offset, wi, var[j]->tangent) +=
            Hf.block(at[i], at[j], wi, var[j]->tangent);
      }
    }
  }
  if (!H.allFinite()) return Status::Error("marginalisation: non-finite information");
  // Eigen-decompositions in Jacobi-scaled form (D^-1 A D^-1, D = sqrt(diag A)): the blocks
  // mix information of 1e11 (bias random walk) with 1e-1 (a far knot), so a threshold
  // relative to the largest eigenvalue of A itself would discard real information.
  const Scaled m_s = ScaledEigen(0.5 * (H.topLeftCorner(m, m) + H.topLeftCorner(m, m).transpose()));
  Eigen::MatrixXd Hmm_pinv = Eigen::MatrixXd::Zero(m, m);
  if (m > 0) {
    const Eigen::VectorXd inv =
        (m_s.values.array() > eps_ * m_s.values.maxCoeff()).select(m_s.values.cwiseInverse(), 0.0);
    const Eigen::MatrixXd V = m_s.d_inv.asDiagonal() * m_s.vectors;
    Hmm_pinv = V * inv.asDiagonal() * V.transpose();
  }
  const Eigen::MatrixXd Hkm = H.bottomLeftCorner(n, m);
  H_kept_ = H.bottomRightCorner(n, n) - Hkm * Hmm_pinv * Hkm.transpose();
  H_kept_ = 0.5 * (H_kept_ + H_kept_.transpose());
  g_kept_ = g.tail(n) - Hkm * Hmm_pinv * g.head(m);
  if (n == 0) {
    if (report) *report = rep;
    return Status::Ok();
  }
  // H* = J^T J by a rank-revealing Cholesky factorisation with complete (diagonal) pivoting
  // of the Jacobi-scaled H* (LAPACK dpstrf: P^T A P = L L^T, A = S H* S, S =
  // diag(1/sqrt(H*_ii)); it stops when the largest remaining Schur-complement diagonal is
  // below relative_eps x trace(A), so the undetermined directions are left out). J = L_r^T P^T
  // S^-1, r0 = L_rr^-1 (P^T S g*)_r: J^T r0 = g* on the kept range. A symmetric eigen-decomposition
  // (Eigen) gave the same prior at 2-10 ms per scan for n = 110-210, ~75 % of the marginalisation
  // (estimator_bench). Eigen's LDLT is no substitute: it pivots on the original diagonal, so its
  // pivots are not ordered and a cut loses information.
  Eigen::VectorXd d_inv = Eigen::VectorXd::Ones(n);
  for (int i = 0; i < n; ++i) {
    if (H_kept_(i, i) > 0) d_inv[i] = 1 / std::sqrt(H_kept_(i, i));
  }
  Eigen::MatrixXd L = d_inv.asDiagonal() * H_kept_ * d_inv.asDiagonal();
  std::vector<int> piv(n);
  std::vector<double> work(2 * n);
  int rank = 0, info = 0;
  const double tol = eps_ * L.trace();  // the trace bounds the largest eigenvalue
  const char uplo = 'L';
  dpstrf_(&uplo, &n, L.data(), &n, piv.data(), &rank, &tol, work.data(), &info, 1);
  if (info < 0) return Status::Error("marginalisation: dpstrf rejected its arguments");
  rep.rank = rank;
  if (rank == 0) {
    if (report) *report = rep;
    return Status::Ok();
  }
  rep.max_pivot = L(0, 0) * L(0, 0);
  rep.min_kept_pivot = L(rank - 1, rank - 1) * L(rank - 1, rank - 1);
  const Eigen::MatrixXd Lr = L.leftCols(rank).triangularView<Eigen::Lower>();
  Eigen::MatrixXd J(rank, n);
  Eigen::VectorXd Pg(rank);
  for (int i = 0; i < n; ++i) {
    const int col = piv[i] - 1;  // row i of P^T A P is row piv[i] of A (1-based)
    J.col(col) = Lr.row(i).transpose() / d_inv[col];
    if (i < rank) Pg[i] = d_inv[col] * g_kept_[col];
  }
  const Eigen::VectorXd r0 = Lr.topRows(rank).triangularView<Eigen::Lower>().solve(Pg);
  std::vector<PriorBlockInfo> infos;
  for (double* ptr : order) {
    const Block& b = blocks_.at(ptr);
    PriorBlockInfo info;
    info.ambient = b.ambient;
    info.tangent = b.tangent;
    info.manifold = b.manifold;
    info.x0.assign(ptr, ptr + b.ambient);
    infos.push_back(std::move(info));
  }
  // Columns of J are in the kept blocks' assembly order, offsets m.. in `order`.
  *prior =
      std::make_unique<MarginalizationPriorFactor>(std::move(infos), std::move(J), std::move(r0));
  *prior_blocks = order;
  if (report) *report = rep;
  return Status::Ok();
}

}  // namespace tunnelsam

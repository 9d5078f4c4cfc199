#include "solvers/marginal_covariance.h"

#include <ceres/ceres.h>
#include <cholmod.h>

#include <Eigen/Dense>
#include <Eigen/OrderingMethods>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <algorithm>
#include <cstdint>
#include <map>
#include <set>
#include <unordered_map>
#include <utility>
#include <vector>

extern "C" void dtrtri_(const char* uplo, const char* diag, const int* n, double* a, const int* lda,
                        int* info, size_t uplo_len, size_t diag_len);

namespace tunnelsam {
namespace {

// Problems up to this many tangent dimensions are factorised densely.
constexpr int kDenseDim = 600;

// The lower triangle of H = J^T J over `blocks` (tangent columns at `offset`), assembled block
// pair by block pair from each residual block's Jacobians: Ceres evaluates them in the
// tangent spaces and robustified, as its solver sees them, and per residual block every
// pair of its variable blocks gets one small dense product J_a^T J_b. Written here because
// neither Ceres nor Eigen forms a block-sparse J^T J through the public API: Ceres'
// Problem::Evaluate gives J as a scalar CRS matrix, and on TagSLAM's test_13 (12.8 k
// residual blocks, 4.8 k columns) that evaluation (0.10 s) and a scalar Gustavson product of
// one triangle over it (0.14 s) were two thirds of the covariance step; Eigen's
// `J.transpose() * J` forms both triangles and was slower still.
Status BlockGram(ceres::Problem* problem, const std::map<const double*, int>& index,
                 const std::vector<int>& offset, const std::vector<int>& size, int dim,
                 Eigen::SparseMatrix<double>* H) {
  const int nb = static_cast<int>(offset.size());
  // Accumulated products per block pair (row block >= column block), column-major in `pool`.
  struct Pair {
    int row_block;
    size_t at;
  };
  std::vector<std::vector<Pair>> col_pairs(nb);
  std::vector<double> pool;
  std::unordered_map<uint64_t, size_t> at_of;
  auto product = [&](int a, int b) -> double* {  // a >= b
    const auto [it, added] =
        at_of.try_emplace((static_cast<uint64_t>(a) << 32) | static_cast<uint32_t>(b), pool.size());
    if (added) {
      col_pairs[b].push_back({a, pool.size()});
      pool.resize(pool.size() + static_cast<size_t>(size[a] * size[b]), 0.0);
    }
    return pool.data() + it->second;
  };
  std::vector<ceres::ResidualBlockId> ids;
  problem->GetResidualBlocks(&ids);
  std::vector<double*> pbs;
  std::vector<int> var;                  // block index per parameter block of the residual, or -1
  std::vector<std::vector<double>> jac;  // row-major m x tangent
  std::vector<double*> jac_ptr;
  std::vector<double> res;
  for (ceres::ResidualBlockId id : ids) {
    problem->GetParameterBlocksForResidualBlock(id, &pbs);
    const int m = problem->GetCostFunctionForResidualBlock(id)->num_residuals();
    const size_t k = pbs.size();
    var.assign(k, -1);
    jac.resize(std::max(jac.size(), k));
    jac_ptr.assign(k, nullptr);
    bool any = false;
    for (size_t i = 0; i < k; ++i) {
      const auto it = index.find(pbs[i]);
      if (it == index.end()) continue;  // constant
      var[i] = it->second;
      jac[i].resize(static_cast<size_t>(m * size[var[i]]));
      jac_ptr[i] = jac[i].data();
      any = true;
    }
    if (!any) continue;
    res.resize(static_cast<size_t>(m));
    double cost = 0;
    if (!problem->EvaluateResidualBlockAssumingParametersUnchanged(id, true, &cost, res.data(),
                                                                   jac_ptr.data())) {
      return Status::Error("marginal covariance: a residual could not be evaluated");
    }
    using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
    for (size_t i = 0; i < k; ++i) {
      if (var[i] < 0) continue;
      const Eigen::Map<const RowMajor> Ji(jac_ptr[i], m, size[var[i]]);
      for (size_t j = 0; j < k; ++j) {
        if (var[j] < 0 || var[j] > var[i]) continue;
        const Eigen::Map<const RowMajor> Jj(jac_ptr[j], m, size[var[j]]);
        Eigen::Map<Eigen::MatrixXd>(product(var[i], var[j]), size[var[i]], size[var[j]])
            .noalias() += Ji.transpose().lazyProduct(Jj);  // tiny: no GEMM blocking
      }
    }
  }
  // Compressed columns, rows ascending (blocks are in offset order).
  std::vector<int> outer(static_cast<size_t>(dim) + 1, 0), inner;
  std::vector<double> values;
  for (int b = 0; b < nb; ++b) {
    std::sort(col_pairs[b].begin(), col_pairs[b].end(),
              [](const Pair& x, const Pair& y) { return x.row_block < y.row_block; });
    for (int c = 0; c < size[b]; ++c) {
      for (const Pair& q : col_pairs[b]) {
        const double* M = pool.data() + q.at;
        for (int r = q.row_block == b ? c : 0; r < size[q.row_block]; ++r) {
          inner.push_back(offset[q.row_block] + r);
          values.push_back(M[c * size[q.row_block] + r]);
        }
      }
      outer[offset[b] + c + 1] = static_cast<int>(inner.size());
    }
  }
  *H = Eigen::SparseMatrix<double>(dim, dim);
  H->resizeNonZeros(static_cast<Eigen::Index>(inner.size()));
  std::copy(outer.begin(), outer.end(), H->outerIndexPtr());
  std::copy(inner.begin(), inner.end(), H->innerIndexPtr());
  std::copy(values.begin(), values.end(), H->valuePtr());
  return Status::Ok();
}

// P H P^T = L D L^T by CHOLMOD's supernodal Cholesky (dense BLAS on the supernodes) in the
// given order (no fill-reducing ordering, no postorder: the wanted columns must stay last);
// `lower` holds the lower triangle. Returns D and the trailing nk x nk unit-lower part of L.
// false where the matrix is not numerically positive definite (a free direction's pivot
// rounded to <= 0): the caller falls back to the simplicial LDL^T. On test_13 (4.8 k columns,
// its 600 trailing tag columns dense) Eigen's simplicial LDL^T alone took 0.08 s.
bool SupernodalTrailing(Eigen::SparseMatrix<double>* lower, int nk, Eigen::VectorXd* D,
                        Eigen::MatrixXd* Lkk) {
  lower->makeCompressed();
  const int n = static_cast<int>(lower->rows());
  cholmod_common c;
  cholmod_start(&c);
  c.print = 0;
  c.error_handler = nullptr;
  c.nmethods = 1;
  c.method[0].ordering = CHOLMOD_NATURAL;
  c.postorder = 0;
  c.supernodal = CHOLMOD_SUPERNODAL;
  c.quick_return_if_not_posdef = 1;
  cholmod_sparse A{};
  A.nrow = A.ncol = static_cast<size_t>(n);
  A.nzmax = static_cast<size_t>(lower->nonZeros());
  A.p = lower->outerIndexPtr();
  A.i = lower->innerIndexPtr();
  A.x = lower->valuePtr();
  A.stype = -1;  // symmetric, lower triangle stored
  A.itype = CHOLMOD_INT;
  A.xtype = CHOLMOD_REAL;
  A.dtype = CHOLMOD_DOUBLE;
  A.sorted = 1;
  A.packed = 1;
  cholmod_factor* L = cholmod_analyze(&A, &c);
  bool ok = L != nullptr && cholmod_factorize(&A, L, &c) && c.status == CHOLMOD_OK &&
            L->minor == static_cast<size_t>(n);
  // Simplicial, packed, LL^T: column j holds L(j, j) first, then its rows below.
  ok = ok && cholmod_change_factor(CHOLMOD_REAL, 1, 0, 1, 1, L, &c);
  if (ok) {
    const int* perm = static_cast<const int*>(L->Perm);
    for (int j = 0; j < n && ok; ++j) ok = perm == nullptr || perm[j] == j;
  }
  if (ok) {
    const int* p = static_cast<const int*>(L->p);
    const int* ri = static_cast<const int*>(L->i);
    const double* x = static_cast<const double*>(L->x);
    D->resize(n);
    *Lkk = Eigen::MatrixXd::Identity(nk, nk);
    for (int j = 0; j < n && ok; ++j) {
      ok = p[j] < p[j + 1] && ri[p[j]] == j;
      if (!ok) break;
      const double d = x[p[j]];
      (*D)[j] = d * d;
      if (j < n - nk) continue;
      for (int k = p[j] + 1; k < p[j + 1]; ++k) (*Lkk)(ri[k] - (n - nk), j - (n - nk)) = x[k] / d;
    }
  }
  cholmod_free_factor(&L, &c);
  cholmod_finish(&c);
  return ok;
}

}  // namespace

Status ComputeMarginalCovariances(ceres::Problem* problem, const std::vector<double*>& wanted,
                                  MarginalCovariances* out, double weak_pivot) {
  *out = MarginalCovariances();
  std::set<double*> want_set;
  for (double* b : wanted) {
    if (!problem->HasParameterBlock(b) || problem->IsParameterBlockConstant(b)) {
      return Status::Error("marginal covariance: not a variable block of the problem");
    }
    if (!want_set.insert(b).second) {
      return Status::Error("marginal covariance: a block is wanted twice");
    }
  }
  std::vector<double*> all, blocks;
  problem->GetParameterBlocks(&all);
  for (double* b : all) {
    if (!problem->IsParameterBlockConstant(b)) blocks.push_back(b);
  }
  std::map<const double*, int> index;  // position in `blocks`
  std::vector<int> block_offset, block_size;
  int dim = 0;
  for (double* b : blocks) {
    index[b] = static_cast<int>(block_offset.size());
    block_offset.push_back(dim);
    block_size.push_back(problem->ParameterBlockTangentSize(b));
    dim += block_size.back();
  }
  auto offset = [&](const double* b) { return block_offset[index.at(b)]; };
  Eigen::SparseMatrix<double> H;
  TS_RETURN_IF_ERROR(BlockGram(problem, index, block_offset, block_size, dim, &H));
  // Each block's own information, before the regulariser.
  for (double* b : blocks) {
    const int o = offset(b), n = problem->ParameterBlockTangentSize(b);
    Eigen::MatrixXd Hb = Eigen::MatrixXd::Zero(n, n);
    for (int c = o; c < o + n; ++c) {
      for (Eigen::SparseMatrix<double>::InnerIterator it(H, c); it; ++it) {
        if (it.row() >= o && it.row() < o + n) Hb(it.row() - o, c - o) = it.value();
      }
    }
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(Hb, Eigen::EigenvaluesOnly);
    if (!(es.eigenvalues()(0) > 1e-10)) out->singular_blocks.push_back(b);
  }
  // The regulariser must stay far below the weakest information that matters (an axial
  // sigma of a metre spread over tens of blocks). One scaled by the largest diagonal entry
  // (1e-9 x 5e10 on the 20 s flight) added ~50 m^-2 per block and capped the window's
  // reported axial sigma at ~4 cm where the data held ~10 cm (issue 6).
  for (int i = 0; i < dim; ++i) H.coeffRef(i, i) += 1e-12 * H.coeff(i, i) + 1e-9;

  // New column order: the other blocks by AMD, then the wanted blocks in the caller's order.
  std::vector<int> rest, want_cols;
  for (double* b : blocks) {
    if (want_set.count(b)) continue;
    for (int i = 0; i < problem->ParameterBlockTangentSize(b); ++i) rest.push_back(offset(b) + i);
  }
  for (double* b : wanted) {
    for (int i = 0; i < problem->ParameterBlockTangentSize(b); ++i) {
      want_cols.push_back(offset(b) + i);
    }
  }
  const int nr = static_cast<int>(rest.size()), nk = static_cast<int>(want_cols.size());
  std::vector<int> new_index(dim, -1);
  if (nr > 0) {
    std::vector<int> rest_of(dim, -1);
    for (int i = 0; i < nr; ++i) rest_of[rest[i]] = i;
    std::vector<Eigen::Triplet<double>> hr;
    for (int c = 0; c < H.outerSize(); ++c) {
      if (rest_of[c] < 0) continue;
      for (Eigen::SparseMatrix<double>::InnerIterator it(H, c); it; ++it) {
        if (rest_of[it.row()] >= 0) hr.emplace_back(rest_of[it.row()], rest_of[c], it.value());
      }
    }
    Eigen::SparseMatrix<double> Hr(nr, nr);
    Hr.setFromTriplets(hr.begin(), hr.end());
    Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> amd;
    Eigen::AMDOrdering<int>()(Hr, amd);  // amd.indices()[new] = old (Eigen's convention)
    for (int k = 0; k < nr; ++k) new_index[rest[amd.indices()[k]]] = k;
  }
  for (int m = 0; m < nk; ++m) new_index[want_cols[m]] = nr + m;
  // P H P^T with P moving column c to new_index[c] (lower triangle suffices for the LDL^T).
  Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> perm(dim);
  for (int c = 0; c < dim; ++c) perm.indices()[c] = new_index[c];
  Eigen::SparseMatrix<double> Hp(dim, dim);
  Hp.selfadjointView<Eigen::Lower>() = H.selfadjointView<Eigen::Lower>().twistedBy(perm);
  // P H P^T = L D L^T with unit-lower L; kept: D and the wanted blocks' trailing part of L.
  Eigen::VectorXd D;
  Eigen::MatrixXd Lkk = Eigen::MatrixXd::Identity(nk, nk);
  bool factorised = false;
  if (dim <= kDenseDim) {
    // Small (the window: ~300): dense Cholesky, several times faster than the simplicial
    // LDL^T of a matrix the dense marginalisation prior fills half of; L_dense = L D^(1/2).
    // It fails where rounding leaves a free direction's pivot <= 0 (the LDL^T does not).
    const Eigen::MatrixXd Hd(Hp);  // lower triangle (all the LLT reads)
    const Eigen::LLT<Eigen::MatrixXd> llt(Hd);
    if (llt.info() == Eigen::Success) {
      const Eigen::MatrixXd& L = llt.matrixLLT();
      D = L.diagonal().array().square();
      for (int c = 0; c < nk; ++c) {
        for (int r = c + 1; r < nk; ++r) Lkk(r, c) = L(nr + r, nr + c) / L(nr + c, nr + c);
      }
      factorised = true;
    }
  }
  if (!factorised) factorised = SupernodalTrailing(&Hp, nk, &D, &Lkk);
  if (!factorised) {
    Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Lower, Eigen::NaturalOrdering<int>>
        ldlt(Hp);
    if (ldlt.info() != Eigen::Success) {
      return Status::Error("marginal covariance: the information matrix could not be factorised");
    }
    D = ldlt.vectorD();
    // The trailing columns of the sparse unit-lower factor (rows below the diagonal).
    const Eigen::SparseMatrix<double>& L = ldlt.matrixL().nestedExpression();
    for (int c = nr; c < dim; ++c) {
      for (Eigen::SparseMatrix<double>::InnerIterator it(L, c); it; ++it) {
        if (it.row() > c) Lkk(it.row() - nr, c - nr) = it.value();
      }
    }
  }

  // Pivots: directions nothing determines.
  bool first = true;
  for (double* b : blocks) {
    bool weak = false;
    for (int i = 0; i < problem->ParameterBlockTangentSize(b); ++i) {
      const double piv = D[new_index[offset(b) + i]];
      if (first || piv < out->weakest_pivot) {
        out->weakest_pivot = piv;
        out->weakest_block = b;
        first = false;
      }
      if (piv < weak_pivot) {
        ++out->weak_directions;
        weak = true;
      }
    }
    if (weak) out->weak_blocks.push_back(b);
  }

  // The wanted blocks' joint marginal C = (L_kk D_k L_kk^T)^-1 = L^-T D^-1 L^-1, of which
  // only the diagonal blocks are returned: C_bb = L^-1(:, b)^T D^-1 L^-1(:, b), rows from the
  // block down (L^-1 is lower triangular). The whole product cost nk^3 (test_13: 600 tag
  // columns, a fifth of the covariance step).
  if (nk > 0) {
    // LAPACK's triangular inverse (n^3 / 3 flops; Eigen's solve against the identity does
    // not skip the zero upper half of the right-hand side: n^3, 19 ms of test_13's 0.12 s).
    Eigen::MatrixXd Linv = Lkk;
    {
      const char uplo = 'L', diag = 'U';
      int info = 0;
      dtrtri_(&uplo, &diag, &nk, Linv.data(), &nk, &info, 1, 1);
      if (info != 0) return Status::Error("marginal covariance: dtrtri failed");
    }
    const Eigen::VectorXd d_inv = D.tail(nk).cwiseInverse();
    int o = 0;
    for (double* b : wanted) {
      const int n = problem->ParameterBlockTangentSize(b);
      const auto cols = Linv.block(o, o, nk - o, n);
      const Eigen::MatrixXd c = cols.transpose() * d_inv.tail(nk - o).asDiagonal() * cols;
      out->covariance.push_back(0.5 * (c + c.transpose()));
      o += n;
    }
  }
  return Status::Ok();
}

Status MarginalCovariance(ceres::Problem* problem, double* block, Eigen::MatrixXd* cov) {
  MarginalCovariances m;
  const Status st = ComputeMarginalCovariances(problem, {block}, &m);
  if (!st.ok()) return st;
  *cov = m.covariance.front();
  return Status::Ok();
}

}  // namespace tunnelsam

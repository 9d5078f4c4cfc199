#include "solvers/marginal_covariance.h"

#include <ceres/ceres.h>

#include <Eigen/Dense>
#include <Eigen/OrderingMethods>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <algorithm>
#include <map>
#include <set>
#include <tuple>
#include <utility>

namespace tunnelsam {
namespace {

// The lower triangle of J^T J for a Jacobian in Ceres' CRS form. Written here because neither
// Eigen nor Ceres' public API has a sparse J^T J that forms only one triangle: Eigen's
// `J.transpose() * J` forms both (0.73 s of the 1.65 s covariance step on TagSLAM's test_14,
// 3.5 M Jacobian entries; this takes about a third of that), and everything downstream reads
// the lower triangle only. Sparse rows go through Gustavson's column-by-column product; runs
// of at least kDenseRun consecutive rows over one column pattern (one residual block: Ceres
// writes all of a block's Jacobian entries) through one dense product A^T A (Eigen's GEMM):
// the window's marginalisation prior (~152 x 158) made the scattered product 2.8 ms of the
// observability report's 5.9 ms; with the dense factorisation below the report fell to 3.1 ms
// at p90 (from 5.6).
// Small blocks stay scattered: with runs of 8 (TagSLAM's 8 x 18 corner blocks) test_14's
// covariances took 0.94 s instead of 0.65 s (the triplets cost more than the GEMMs save).
constexpr int kDenseRun = 32;
// Problems up to this many tangent dimensions are factorised densely.
constexpr int kDenseDim = 600;

Eigen::SparseMatrix<double> LowerGram(ceres::CRSMatrix* jacobian, int dim) {
  ceres::CRSMatrix& J = *jacobian;
  // Rows with their columns ascending (Ceres writes them so; kept cheap to check).
  for (int r = 0; r < J.num_rows; ++r) {
    const int b = J.rows[r], e = J.rows[r + 1];
    if (std::is_sorted(J.cols.begin() + b, J.cols.begin() + e)) continue;
    std::vector<std::pair<int, double>> row;
    for (int i = b; i < e; ++i) row.emplace_back(J.cols[i], J.values[i]);
    std::sort(row.begin(), row.end());
    for (int i = b; i < e; ++i) std::tie(J.cols[i], J.values[i]) = row[i - b];
  }
  // Dense runs: [first row, end row) over the first row's columns.
  std::vector<char> dense_row(J.num_rows, 0);
  std::vector<Eigen::Triplet<double>> dense_terms;
  for (int r0 = 0; r0 < J.num_rows;) {
    const int m = J.rows[r0 + 1] - J.rows[r0];
    int r1 = r0 + 1;
    while (r1 < J.num_rows && J.rows[r1 + 1] - J.rows[r1] == m &&
           std::equal(J.cols.begin() + J.rows[r1], J.cols.begin() + J.rows[r1 + 1],
                      J.cols.begin() + J.rows[r0])) {
      ++r1;
    }
    if (r1 - r0 >= kDenseRun && m >= kDenseRun) {
      const Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>
          A(&J.values[J.rows[r0]], r1 - r0, m);
      Eigen::MatrixXd G = Eigen::MatrixXd::Zero(m, m);
      G.selfadjointView<Eigen::Lower>().rankUpdate(A.transpose());
      const int* c = &J.cols[J.rows[r0]];
      for (int j = 0; j < m; ++j) {
        for (int i = j; i < m; ++i) dense_terms.emplace_back(c[i], c[j], G(i, j));
      }
      std::fill(dense_row.begin() + r0, dense_row.begin() + r1, 1);
    }
    r0 = r1;
  }
  // J's columns (J^T's rows): row indices and values per column, rows ascending.
  std::vector<int> col_start(dim + 1, 0);
  for (int r = 0; r < J.num_rows; ++r) {
    if (dense_row[r]) continue;
    for (int i = J.rows[r]; i < J.rows[r + 1]; ++i) ++col_start[J.cols[i] + 1];
  }
  for (int c = 0; c < dim; ++c) col_start[c + 1] += col_start[c];
  std::vector<int> col_rows(col_start[dim]);
  std::vector<double> col_vals(col_start[dim]);
  {
    std::vector<int> next(col_start.begin(), col_start.end() - 1);
    for (int r = 0; r < J.num_rows; ++r) {
      if (dense_row[r]) continue;
      for (int i = J.rows[r]; i < J.rows[r + 1]; ++i) {
        const int k = next[J.cols[i]]++;
        col_rows[k] = r;
        col_vals[k] = J.values[i];
      }
    }
  }
  // H(:, j) for rows >= j: sum over the rows r of J holding column j of J(r, j) J(r, k).
  std::vector<double> acc(dim, 0.0);
  std::vector<int> mark(dim, -1), pattern;
  std::vector<int> outer(dim + 1, 0), inner;
  std::vector<double> values;
  inner.reserve(2 * J.cols.size());
  values.reserve(2 * J.cols.size());
  for (int j = 0; j < dim; ++j) {
    pattern.clear();
    for (int p = col_start[j]; p < col_start[j + 1]; ++p) {
      const int r = col_rows[p];
      const double v = col_vals[p];
      // Start at column j in row r.
      const int* first = std::lower_bound(&J.cols[J.rows[r]], &J.cols[0] + J.rows[r + 1], j);
      for (int i = static_cast<int>(first - &J.cols[0]); i < J.rows[r + 1]; ++i) {
        const int k = J.cols[i];
        if (mark[k] != j) {
          mark[k] = j;
          acc[k] = 0;
          pattern.push_back(k);
        }
        acc[k] += v * J.values[i];
      }
    }
    std::sort(pattern.begin(), pattern.end());
    for (int k : pattern) {
      inner.push_back(k);
      values.push_back(acc[k]);
    }
    outer[j + 1] = static_cast<int>(inner.size());
  }
  Eigen::SparseMatrix<double> H(dim, dim);
  H.resizeNonZeros(static_cast<Eigen::Index>(inner.size()));
  std::copy(outer.begin(), outer.end(), H.outerIndexPtr());
  std::copy(inner.begin(), inner.end(), H.innerIndexPtr());
  std::copy(values.begin(), values.end(), H.valuePtr());
  if (dense_terms.empty()) return H;
  Eigen::SparseMatrix<double> D(dim, dim);
  D.setFromTriplets(dense_terms.begin(), dense_terms.end());
  return H + D;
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
  std::map<const double*, int> offset;
  int dim = 0;
  for (double* b : blocks) {
    offset[b] = dim;
    dim += problem->ParameterBlockTangentSize(b);
  }
  ceres::Problem::EvaluateOptions eo;
  eo.parameter_blocks = blocks;
  ceres::CRSMatrix crs;
  if (!problem->Evaluate(eo, nullptr, nullptr, nullptr, &crs) || crs.num_cols != dim) {
    return Status::Error("marginal covariance: a residual could not be evaluated");
  }
  Eigen::SparseMatrix<double> H = LowerGram(&crs, dim);
  // Each block's own information, before the regulariser.
  for (double* b : blocks) {
    const int o = offset[b], n = problem->ParameterBlockTangentSize(b);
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
    for (int i = 0; i < problem->ParameterBlockTangentSize(b); ++i) rest.push_back(offset[b] + i);
  }
  for (double* b : wanted) {
    for (int i = 0; i < problem->ParameterBlockTangentSize(b); ++i) {
      want_cols.push_back(offset[b] + i);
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
      const double piv = D[new_index[offset[b] + i]];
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

  // The wanted blocks' joint marginal: (L_kk D_k L_kk^T)^-1.
  if (nk > 0) {
    const Eigen::MatrixXd Linv =
        Lkk.triangularView<Eigen::UnitLower>().solve(Eigen::MatrixXd::Identity(nk, nk));
    const Eigen::MatrixXd C = Linv.transpose() * D.tail(nk).cwiseInverse().asDiagonal() * Linv;
    int o = 0;
    for (double* b : wanted) {
      const int n = problem->ParameterBlockTangentSize(b);
      Eigen::MatrixXd c = C.block(o, o, n, n);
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

#include "solvers/marginal_covariance.h"

#include <ceres/ceres.h>

#include <Eigen/Dense>
#include <Eigen/OrderingMethods>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <map>
#include <set>

namespace tunnelsam {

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
  std::vector<Eigen::Triplet<double>> tr;
  tr.reserve(crs.values.size());
  for (int r = 0; r < crs.num_rows; ++r) {
    for (int i = crs.rows[r]; i < crs.rows[r + 1]; ++i) {
      tr.emplace_back(r, crs.cols[i], crs.values[i]);
    }
  }
  Eigen::SparseMatrix<double> J(crs.num_rows, dim);
  J.setFromTriplets(tr.begin(), tr.end());
  Eigen::SparseMatrix<double> H = J.transpose() * J;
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
  std::vector<Eigen::Triplet<double>> hp;
  hp.reserve(H.nonZeros());
  for (int c = 0; c < H.outerSize(); ++c) {
    for (Eigen::SparseMatrix<double>::InnerIterator it(H, c); it; ++it) {
      hp.emplace_back(new_index[it.row()], new_index[c], it.value());
    }
  }
  Eigen::SparseMatrix<double> Hp(dim, dim);
  Hp.setFromTriplets(hp.begin(), hp.end());
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Lower, Eigen::NaturalOrdering<int>>
      ldlt(Hp);
  if (ldlt.info() != Eigen::Success) {
    return Status::Error("marginal covariance: the information matrix could not be factorised");
  }
  const Eigen::VectorXd D = ldlt.vectorD();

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
    // The trailing columns of the sparse unit-lower factor (rows below the diagonal).
    const Eigen::SparseMatrix<double>& L = ldlt.matrixL().nestedExpression();
    Eigen::MatrixXd Lkk = Eigen::MatrixXd::Identity(nk, nk);
    for (int c = nr; c < dim; ++c) {
      for (Eigen::SparseMatrix<double>::InnerIterator it(L, c); it; ++it) {
        if (it.row() > c) Lkk(it.row() - nr, c - nr) = it.value();
      }
    }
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

#include "solvers/marginal_covariance.h"

#include <ceres/ceres.h>

#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <vector>

namespace tunnelsam {

Status MarginalCovariance(ceres::Problem* problem, double* block, Eigen::MatrixXd* cov) {
  if (!problem->HasParameterBlock(block) || problem->IsParameterBlockConstant(block)) {
    return Status::Error("marginal covariance: not a variable block of the problem");
  }
  std::vector<double*> all, blocks{block};
  problem->GetParameterBlocks(&all);
  for (double* b : all) {
    if (b != block && !problem->IsParameterBlockConstant(b)) blocks.push_back(b);
  }
  ceres::Problem::EvaluateOptions eo;
  eo.parameter_blocks = blocks;
  ceres::CRSMatrix crs;
  if (!problem->Evaluate(eo, nullptr, nullptr, nullptr, &crs)) {
    return Status::Error("marginal covariance: a residual could not be evaluated");
  }
  std::vector<Eigen::Triplet<double>> tr;
  tr.reserve(crs.values.size());
  for (int r = 0; r < crs.num_rows; ++r) {
    for (int i = crs.rows[r]; i < crs.rows[r + 1]; ++i) {
      tr.emplace_back(r, crs.cols[i], crs.values[i]);
    }
  }
  Eigen::SparseMatrix<double> J(crs.num_rows, crs.num_cols);
  J.setFromTriplets(tr.begin(), tr.end());
  Eigen::SparseMatrix<double> H = J.transpose() * J;
  // The regulariser must stay far below the weakest information that matters (an axial
  // sigma of a metre, spread over tens of blocks). One scaled by the largest diagonal entry
  // (1e-9 x 5e10 on that flight) added ~50 m^-2 per block and capped the window's
  // reported axial sigma at ~4 cm where the data held ~10 cm (issue 6, 20 s flight).
  std::vector<Eigen::Triplet<double>> d;
  d.reserve(H.rows());
  for (int i = 0; i < H.rows(); ++i) d.emplace_back(i, i, 1e-12 * H.coeff(i, i) + 1e-9);
  Eigen::SparseMatrix<double> reg(H.rows(), H.cols());
  reg.setFromTriplets(d.begin(), d.end());
  H += reg;
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt(H);
  if (ldlt.info() != Eigen::Success) {
    return Status::Error("marginal covariance: the information matrix is not positive definite");
  }
  const int n = problem->ParameterBlockTangentSize(block);
  const Eigen::MatrixXd S = ldlt.solve(Eigen::MatrixXd::Identity(H.rows(), n));
  *cov = S.topRows(n);
  *cov = 0.5 * (*cov + cov->transpose()).eval();
  return Status::Ok();
}

}  // namespace tunnelsam

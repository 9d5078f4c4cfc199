// Marginal covariances of chosen parameter blocks given every residual of a Ceres problem,
// in the blocks' tangent spaces. Used by the window's observability report (the newest
// pose) and TagSLAM's final batch (tags, static bodies, extrinsics). Why not
// ceres::Covariance: its sparse QR fails on any rank-deficient system (the window leaves
// gauges free; TagSLAM's frames tied only by fake odometry) and took 2.4 s on test_14; its
// dense SVD is O(n^3). Here H = J^T J over the problem's variable blocks gets a regulariser
// that cannot create information of its own (1e-12 of each diagonal entry + 1e-9), the
// wanted blocks are ordered last (the rest by AMD), and one LDL^T gives their joint marginal
// as the inverse of the trailing Schur complement, L_kk D_k L_kk^T: sparse above 600 columns
// (CHOLMOD's supernodal Cholesky; Eigen's simplicial LDL^T where that finds the matrix not
// numerically positive definite), a dense Cholesky below (the window's ~300, half filled by
// its marginalisation prior).
// The pivots name directions nothing determines.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "core/common/status.h"

namespace ceres {
class Problem;
}

namespace tunnelsam {

struct MarginalCovariances {
  std::vector<Eigen::MatrixXd> covariance;  // per wanted block, tangent x tangent
  // Blocks with a pivot below `weak_pivot` (information in whitened units: 1e-6 = a
  // conditional sigma of 1000 m or rad), each once, in the problem's block order.
  std::vector<const double*> weak_blocks;
  int weak_directions = 0;
  // Blocks whose own information J_b^T J_b (before the regulariser) has an eigenvalue
  // <= 1e-10: not pinned down by their factors even with every other block held (necessary,
  // not sufficient: couplings can still leave the joint system singular — weak_blocks).
  std::vector<const double*> singular_blocks;
  double weakest_pivot = 0;  // over all variable blocks
  const double* weakest_block = nullptr;
};

// Every wanted block must be a variable block of `problem` (listed once); with none wanted
// only the checks run. Residuals are evaluated with the problem's robust losses (as the
// solver sees them).
Status ComputeMarginalCovariances(ceres::Problem* problem, const std::vector<double*>& wanted,
                                  MarginalCovariances* out, double weak_pivot = 1e-6);

// One block's marginal covariance.
Status MarginalCovariance(ceres::Problem* problem, double* block, Eigen::MatrixXd* cov);

}  // namespace tunnelsam

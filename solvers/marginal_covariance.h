// Marginal covariance of one parameter block given every residual of a Ceres problem, in
// the block's tangent space. For the window's observability report: the window leaves
// gauges free (the map's slide along a straight tube, no absolute position without a
// prior), so the information matrix may be singular, which ceres::Covariance's sparse QR
// rejects and its dense SVD pays O(n^3) for on every keyframe. Here H = J^T J over the
// problem's variable blocks gets a regulariser that cannot create information of its own
// (1e-12 of each diagonal entry plus 1e-9 absolute), and the block's columns of H^-1 come
// from one sparse LDLT (Eigen).
#pragma once

#include <Eigen/Core>

#include "core/common/status.h"

namespace ceres {
class Problem;
}

namespace tunnelsam {

// `block` must be a variable block of `problem`. `cov` gets tangent x tangent. Residuals
// are evaluated with the problem's robust losses (as the solver sees them).
Status MarginalCovariance(ceres::Problem* problem, double* block, Eigen::MatrixXd* cov);

}  // namespace tunnelsam

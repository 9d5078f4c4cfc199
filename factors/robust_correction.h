// Ceres' robust-loss correction of one residual block (internal/ceres/corrector.cc, Triggs
// et al. 1999): with s = |r|^2 and rho = loss(s), the block's residual and Jacobian become
//   r -> residual_scale r,  J -> sqrt_rho1 (J - (alpha / s) r r^T J),
// so that J^T J and J^T r are the robustified Gauss-Newton terms. alpha is 0 for the concave
// losses (rho'' <= 0), where both scales are sqrt(rho'). Shared by the blocks that apply a
// loss themselves (CylinderSegmentFactor, per row) and the marginaliser (per block).
#pragma once

#include <ceres/loss_function.h>

#include <algorithm>
#include <cmath>

namespace tunnelsam {

struct RobustCorrection {
  double rho = 0;  // loss(s): the block's cost is rho / 2
  double sqrt_rho1 = 1, alpha = 0, residual_scale = 1;
};

inline RobustCorrection CorrectionFor(const ceres::LossFunction& loss, double s) {
  double rho[3];
  loss.Evaluate(s, rho);
  RobustCorrection c;
  c.rho = rho[0];
  c.sqrt_rho1 = std::sqrt(std::max(rho[1], 0.0));
  if (s > 0 && rho[2] > 0) {
    const double D = 1 + 2 * s * rho[2] / rho[1];
    c.alpha = 1 - std::sqrt(std::max(D, 0.0));
  }
  c.residual_scale = c.sqrt_rho1 / (1 - c.alpha);
  return c;
}

}  // namespace tunnelsam

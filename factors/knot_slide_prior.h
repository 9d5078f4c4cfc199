// Prior on where a knot sits along the spine: r = t0 . (r - r0) / sigma, with r0, t0 the
// knot's position and tangent when it was created. Along a straight tube the cylinder
// residuals do not depend on it (the knot's place along the axis is a sampling choice of the
// map builder, one chord from its neighbour); this fixes that gauge and nothing else: the
// cross-section position, tangent and radius stay with the data. (An isotropic position
// prior also pulls the cross-section towards the first placement, which came from a
// drifting pose, and tilts the map.) Block: knot [r, t, rho] (KnotManifold).
#pragma once

#include <ceres/sized_cost_function.h>

#include <Eigen/Core>

namespace tunnelsam {

class KnotSlidePrior final : public ceres::SizedCostFunction<1, 7> {
 public:
  KnotSlidePrior(const Eigen::Vector3d& r0, const Eigen::Vector3d& t0, double sigma)
      : r0_(r0), w_(t0.normalized() / sigma) {}

  bool Evaluate(double const* const* x, double* residuals, double** jacobians) const override {
    const Eigen::Map<const Eigen::Vector3d> r(x[0]);
    residuals[0] = w_.dot(r - r0_);
    if (jacobians && jacobians[0]) {
      Eigen::Map<Eigen::Matrix<double, 1, 7>> J(jacobians[0]);
      J.setZero();
      J.head<3>() = w_.transpose();
    }
    return true;
  }

 private:
  Eigen::Vector3d r0_, w_;
};

}  // namespace tunnelsam

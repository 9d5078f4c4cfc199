// A knot's slide along the spine relative to the keyframe whose scan placed it:
// r = t0 . ((r - p) - d0) / sigma, with t0 the knot's tangent and d0 = r0 - p0 its offset
// from the keyframe's position when it was created. Like KnotSlidePrior it fixes where the
// knot sits along a straight tube (a sampling choice of the map builder), but it says so in
// the keyframe's terms, which is what the scan knew: shifting keyframe and knot together
// along the axis leaves it unchanged. The absolute form claims the knot's world position
// along the axis at every placement; chained by the chord factors, those claims add up to an
// axial anchor that tightens with every metre flown (the window's axial NEES of ~50).
// Blocks: knot [r, t, rho] (KnotManifold), keyframe pose [p, q] (PoseManifold).
#pragma once

#include <ceres/sized_cost_function.h>

#include <Eigen/Core>

namespace tunnelsam {

class KnotSlideRelativePrior final : public ceres::SizedCostFunction<1, 7, 7> {
 public:
  KnotSlideRelativePrior(const Eigen::Vector3d& d0, const Eigen::Vector3d& t0, double sigma)
      : d0_(d0), w_(t0.normalized() / sigma) {}

  bool Evaluate(double const* const* x, double* residuals, double** jacobians) const override {
    const Eigen::Map<const Eigen::Vector3d> r(x[0]), p(x[1]);
    residuals[0] = w_.dot(r - p - d0_);
    if (jacobians && jacobians[0]) {
      Eigen::Map<Eigen::Matrix<double, 1, 7>> J(jacobians[0]);
      J.setZero();
      J.head<3>() = w_.transpose();
    }
    if (jacobians && jacobians[1]) {
      Eigen::Map<Eigen::Matrix<double, 1, 7>> J(jacobians[1]);
      J.setZero();
      J.head<3>() = -w_.transpose();
    }
    return true;
  }

 private:
  Eigen::Vector3d d0_, w_;
};

}  // namespace tunnelsam

// Smoothness of the tunnel spine's curvature: the bend between knots a and b against the bend
// between b and c, r = (t_a x t_b - t_b x t_c) / (chord sigma), sigma in [1/m] per chord.
// KnotChainFactor's bend term pulls every pair towards straight, which biases a real bend
// (a 12 m radius is 1.7 of its sigmas per pair); this term is zero along any circular arc
// and penalises what no penstock has: a spine that zig-zags from knot to knot (seen where
// knots are observed only at close range, from a hover in front of the gate). Blocks: three
// consecutive knots [r, t, rho] (KnotManifold).
#pragma once

#include <ceres/autodiff_cost_function.h>

#include <Eigen/Core>

namespace tunnelsam {

class KnotBendChangeFactor {
 public:
  KnotBendChangeFactor(double chord_length, double sigma) : inv_(1.0 / (chord_length * sigma)) {}

  template <typename T>
  bool operator()(const T* a, const T* b, const T* c, T* r) const {
    using Vec3 = Eigen::Matrix<T, 3, 1>;
    const Vec3 ta = Vec3(a[3], a[4], a[5]).normalized();
    const Vec3 tb = Vec3(b[3], b[4], b[5]).normalized();
    const Vec3 tc = Vec3(c[3], c[4], c[5]).normalized();
    const Vec3 d = ta.cross(tb) - tb.cross(tc);
    for (int k = 0; k < 3; ++k) r[k] = d[k] * T(inv_);
    return true;
  }

  static ceres::CostFunction* Create(double chord_length, double sigma) {
    return new ceres::AutoDiffCostFunction<KnotBendChangeFactor, 3, 7, 7, 7>(
        new KnotBendChangeFactor(chord_length, sigma));
  }

 private:
  double inv_;
};

}  // namespace tunnelsam

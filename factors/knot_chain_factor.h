// Smoothness of the knot chain between adjacent knots a and b (c = unit chord):
//   r0 = (|r_b - r_a| - l) / sigma_chord                      chord length
//   r1..3 = c x (t_a + t_b) / |t_a + t_b| / sigma_tangent     tangents symmetric about the
//                                                             chord (any circular arc)
//   r4..6 = (t_a x t_b) / (l sigma_curvature)                 bending (curvature ~ angle / l)
//   r7 = (rho_b - rho_a) / sigma_radius                       radius smoothness
// Blocks: knot a, knot b [r, t, rho] (KnotManifold). Sigmas come from the caller's config.
#pragma once

#include <ceres/autodiff_cost_function.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <string>

namespace tunnelsam {

struct KnotChainSigmas {
  double chord = 0.01;     // [m]
  double tangent = 0.01;   // [rad]
  double curvature = 0.1;  // [1/m]: penstock bends have radii of several diameters (>= 10 m)
  double radius = 0.01;    // [m] per chord
  // KnotBendChangeFactor over three consecutive knots [1/m] (0: none), window and batch. Zero
  // along any circular arc, so it smooths the knot-to-knot tangent zig-zag without flattening
  // the bends: 12 seeds of the 60 s flight, window inclination RMSE mean / max 0.51 / 0.73 deg
  // without it, 0.39 / 0.74 at 0.1, 0.28 / 0.55 at 0.03; the batch at 0.03 (after that window)
  // the cleanest of four variants (own-map cross-section <= 0.22 cm on every seed, where 0.1
  // left one seed at 1 / 6 cm), docs/ESTIMATOR.md. (Under the restarted trust region of
  // before 2026-12-20 it made the window's map worse.)
  double curvature_change = 0.03;

  bool IsValid(std::string* why) const {
    if (!(chord > 0 && tangent > 0 && curvature > 0 && radius > 0 && curvature_change >= 0)) {
      if (why) *why = "chain: sigmas must be > 0 (curvature_change >= 0, 0 = off)";
      return false;
    }
    return true;
  }
  template <class V>
  void Visit(V& v) {
    v("chord", chord, "knot spacing deviation from the nominal chord [m]");
    v("tangent", tangent, "knot tangents' asymmetry about their chord [rad]");
    v("curvature", curvature, "bending between adjacent knots [1/m]");
    v("radius", radius, "radius change per chord [m]");
    v("curvature_change", curvature_change,
      "bend change over three knots [1/m] (0: off; zero along any circular arc)");
  }
};

class KnotChainFactor {
 public:
  KnotChainFactor(double chord_length, const KnotChainSigmas& s) : l_(chord_length), s_(s) {}

  template <typename T>
  bool operator()(const T* a, const T* b, T* r) const {
    using Vec3 = Eigen::Matrix<T, 3, 1>;
    const Vec3 d = Vec3(b[0], b[1], b[2]) - Vec3(a[0], a[1], a[2]);
    const T len = d.norm();
    const Vec3 c = d / len;
    const Vec3 ta = Vec3(a[3], a[4], a[5]).normalized(), tb = Vec3(b[3], b[4], b[5]).normalized();
    const Vec3 sum = ta + tb;
    const Vec3 sym = c.cross(sum) / sum.norm();
    const Vec3 bend = ta.cross(tb);
    r[0] = (len - T(l_)) / T(s_.chord);
    for (int k = 0; k < 3; ++k) {
      r[1 + k] = sym[k] / T(s_.tangent);
      r[4 + k] = bend[k] / T(l_ * s_.curvature);
    }
    r[7] = (b[6] - a[6]) / T(s_.radius);
    return true;
  }

  static ceres::CostFunction* Create(double chord_length, const KnotChainSigmas& s) {
    return new ceres::AutoDiffCostFunction<KnotChainFactor, 8, 7, 7>(
        new KnotChainFactor(chord_length, s));
  }

 private:
  double l_;
  KnotChainSigmas s_;
};

}  // namespace tunnelsam

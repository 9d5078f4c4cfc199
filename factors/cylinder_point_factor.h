// A lidar point against the tunnel surface between two knots (thesis C_r, DESIGN "cylinder
// residual"): w = T_W_B T_B_L p_L, u* = argmin_u |B(u) - w| on the segment's cubic Bezier
// (the construction of core/map/bezier_segment.h), r = (|w - B(u*)| - rho(u*)) / sigma.
// Blocks: pose T_W_B [p, q] (PoseManifold), knot a, knot b [r, t, rho] (KnotManifold).
// u* is found in double; one Newton step in Jet arithmetic from it carries du*/dparams
// (implicit function theorem), so the Jacobian includes the radius slope. The residual is
// continuous across knots: at a segment end it equals the neighbouring segment's.
#pragma once

#include <ceres/autodiff_cost_function.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>

#include "core/geometry/se3.h"
#include "core/map/bezier_segment.h"
#include "factors/knot_manifold.h"

namespace tunnelsam {

class CylinderPointFactor {
 public:
  CylinderPointFactor(const Eigen::Vector3d& p_L, const Pose& T_B_L, double sigma)
      : p_B_(T_B_L * p_L), inv_sigma_(1.0 / sigma) {}

  template <typename T>
  bool operator()(const T* pose, const T* knot_a, const T* knot_b, T* residual) const {
    using Vec3 = Eigen::Matrix<T, 3, 1>;
    const Eigen::Map<const Vec3> p(pose);
    const Eigen::Map<const Eigen::Quaternion<T>> q(pose + 3);
    const Vec3 w = q * p_B_.cast<T>() + p;
    const Vec3 ra(knot_a[0], knot_a[1], knot_a[2]), rb(knot_b[0], knot_b[1], knot_b[2]);
    const Vec3 ta = Vec3(knot_a[3], knot_a[4], knot_a[5]).normalized();
    const Vec3 tb = Vec3(knot_b[3], knot_b[4], knot_b[5]).normalized();
    Vec3 P[4];
    BezierControlPoints<T>(ra, ta, rb, tb, P);
    // Inner solve in double: safeguarded Newton on g(u) = (B(u) - w) . B'(u), from the
    // projection onto the chord.
    Eigen::Vector3d Pd[4];
    for (int i = 0; i < 4; ++i) {
      for (int k = 0; k < 3; ++k) Pd[i][k] = ValueOf(P[i][k]);
    }
    const Eigen::Vector3d wd(ValueOf(w[0]), ValueOf(w[1]), ValueOf(w[2]));
    const Eigen::Vector3d chord = Pd[3] - Pd[0];
    double u = std::clamp((wd - Pd[0]).dot(chord) / chord.squaredNorm(), 0.0, 1.0);
    for (int it = 0; it < 30; ++it) {
      const Eigen::Vector3d e = BezierPoint(Pd, u) - wd, d1 = BezierDerivative(Pd, u);
      const double g = e.dot(d1), gp = d1.squaredNorm() + e.dot(BezierSecondDerivative(Pd, u));
      const double next = std::clamp(u - g / (gp > 0 ? gp : d1.squaredNorm()), 0.0, 1.0);
      if (std::abs(next - u) < 1e-14) {
        u = next;
        break;
      }
      u = next;
    }
    T uT(u);
    if (u > 0 && u < 1) {  // interior stationary point: carry du*/dparams
      const Vec3 e = BezierPoint(P, uT) - w, d1 = BezierDerivative(P, uT);
      const T g = e.dot(d1);
      const double gp = ValueOf(d1.squaredNorm() + e.dot(BezierSecondDerivative(P, uT)));
      if (gp > 0) uT = uT - g / T(gp);
    }
    const T dist = (w - BezierPoint(P, uT)).norm();
    residual[0] = (dist - SegmentRadius(T(knot_a[6]), T(knot_b[6]), uT)) * T(inv_sigma_);
    return true;
  }

  static ceres::CostFunction* Create(const Eigen::Vector3d& p_L, const Pose& T_B_L, double sigma) {
    return new ceres::AutoDiffCostFunction<CylinderPointFactor, 1, 7, 7, 7>(
        new CylinderPointFactor(p_L, T_B_L, sigma));
  }

 private:
  Eigen::Vector3d p_B_;
  double inv_sigma_;
};

}  // namespace tunnelsam

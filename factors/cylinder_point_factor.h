// A lidar point against the tunnel surface between two knots (thesis C_r, DESIGN "cylinder
// residual"): w = T_W_B T_B_L p_L, u* = argmin_u |B(u) - w| on the segment's cubic Bezier
// (the construction of core/map/bezier_segment.h), r = (|w - B(u*)| - rho(u*)) / sigma;
// where u* is clamped to an end, B(u*) is the foot on that end's tangent line instead.
// Blocks: pose T_W_B [p, q] (PoseManifold), knot a, knot b [r, t, rho] (KnotManifold).
// The residual is continuous across knots: at a segment end it equals the neighbouring
// segment's.
//
// CylinderPointResidual is the templated definition (Jets carry du*/dparams through one
// Newton step from the converged u*: implicit function theorem). CylinderPointFactor is the
// same residual with hand-written Jacobians, because the autodiff one (Jet<21> through the
// Bezier construction and the Newton step) was the window solver's largest cost: envelope
// theorem (d|w - B|/du = 0 at an interior u*), du*/dx from g(u) = (B(u) - w) . B'(u) = 0,
// and a 12-wide Jet only through the control-point construction (shared by nothing else).
// tests/factors/tunnel_factors_test.cc checks the two against each other.
#pragma once

#include <ceres/autodiff_cost_function.h>
#include <ceres/jet.h>
#include <ceres/sized_cost_function.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cstdint>
#include <cstring>

#include "core/geometry/se3.h"
#include "core/map/bezier_segment.h"
#include "factors/knot_manifold.h"

namespace tunnelsam {

namespace cylinder_detail {

// u* on the Bezier P for the point w: safeguarded Newton on g(u) = (B(u) - w) . B'(u) from
// the projection onto the chord, clamped to [0, 1].
inline double ClosestParameter(const Eigen::Vector3d P[4], const Eigen::Vector3d& w) {
  const Eigen::Vector3d chord = P[3] - P[0];
  double u = std::clamp((w - P[0]).dot(chord) / chord.squaredNorm(), 0.0, 1.0);
  for (int it = 0; it < 30; ++it) {
    const Eigen::Vector3d e = BezierPoint(P, u) - w, d1 = BezierDerivative(P, u);
    const double g = e.dot(d1), gp = d1.squaredNorm() + e.dot(BezierSecondDerivative(P, u));
    const double next = std::clamp(u - g / (gp > 0 ? gp : d1.squaredNorm()), 0.0, 1.0);
    if (std::abs(next - u) < 1e-14) return next;
    u = next;
  }
  return u;
}

}  // namespace cylinder_detail

class CylinderPointResidual {
 public:
  CylinderPointResidual(const Eigen::Vector3d& p_L, const Pose& T_B_L, double sigma)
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
    Eigen::Vector3d Pd[4];
    for (int i = 0; i < 4; ++i) {
      for (int k = 0; k < 3; ++k) Pd[i][k] = ValueOf(P[i][k]);
    }
    const Eigen::Vector3d wd(ValueOf(w[0]), ValueOf(w[1]), ValueOf(w[2]));
    const double u = cylinder_detail::ClosestParameter(Pd, wd);
    T uT(u);
    if (u > 0 && u < 1) {  // interior stationary point: carry du*/dparams
      const Vec3 e = BezierPoint(P, uT) - w, d1 = BezierDerivative(P, uT);
      const T g = e.dot(d1);
      const double gp = ValueOf(d1.squaredNorm() + e.dot(BezierSecondDerivative(P, uT)));
      if (gp > 0) uT = uT - g / T(gp);
    }
    Vec3 foot = BezierPoint(P, uT);
    if (u <= 0 || u >= 1) {  // beyond an end: the foot on the end's tangent line
      const Vec3 d1 = BezierDerivative(P, uT);
      if (ValueOf(d1.squaredNorm()) > 0) foot += ((w - foot).dot(d1) / d1.squaredNorm()) * d1;
    }
    const T dist = (w - foot).norm();
    residual[0] = (dist - SegmentRadius(T(knot_a[6]), T(knot_b[6]), uT)) * T(inv_sigma_);
    return true;
  }

  static ceres::CostFunction* CreateAutoDiff(const Eigen::Vector3d& p_L, const Pose& T_B_L,
                                             double sigma) {
    return new ceres::AutoDiffCostFunction<CylinderPointResidual, 1, 7, 7, 7>(
        new CylinderPointResidual(p_L, T_B_L, sigma));
  }

 private:
  Eigen::Vector3d p_B_;
  double inv_sigma_;
};

class CylinderPointFactor final : public ceres::SizedCostFunction<1, 7, 7, 7> {
 public:
  CylinderPointFactor(const Eigen::Vector3d& p_L, const Pose& T_B_L, double sigma)
      : p_B_(T_B_L * p_L), inv_sigma_(1.0 / sigma) {}

  static ceres::CostFunction* Create(const Eigen::Vector3d& p_L, const Pose& T_B_L, double sigma) {
    return new CylinderPointFactor(p_L, T_B_L, sigma);
  }

  bool Evaluate(double const* const* x, double* residuals, double** jacobians) const override {
    const bool need_knots = jacobians && (jacobians[1] || jacobians[2]);
    Eigen::Vector3d P[4];
    Eigen::Matrix<double, 3, 12> dP[4];
    ControlPoints(x[1], x[2], need_knots, P, dP);
    EvaluatePoint(p_B_, inv_sigma_, P, dP, x, residuals, jacobians);
    return true;
  }

  // The segment's control points of knots a, b [r, t, rho]; with their Jacobian w.r.t.
  // (r_a, t_a, r_b, t_b) when with_jacobian (dP is left alone otherwise).
  static void ControlPoints(const double* ka, const double* kb, bool with_jacobian,
                            Eigen::Vector3d P[4], Eigen::Matrix<double, 3, 12> dP[4]) {
    using Vec3 = Eigen::Vector3d;
    if (with_jacobian) {
      SegmentControlPoints(ka, kb, P, dP);
    } else {
      BezierControlPoints<double>(Vec3(ka[0], ka[1], ka[2]), Vec3(ka[3], ka[4], ka[5]).normalized(),
                                  Vec3(kb[0], kb[1], kb[2]), Vec3(kb[3], kb[4], kb[5]).normalized(),
                                  P);
    }
  }

  // The residual of the body-frame point p_B (and its ambient Jacobians where asked) given
  // the segment's control points P (and dP when jacobians[1] or [2] is asked for).
  static void EvaluatePoint(const Eigen::Vector3d& p_B, double inv_sigma,
                            const Eigen::Vector3d P[4], const Eigen::Matrix<double, 3, 12> dP[4],
                            double const* const* x, double* residuals, double** jacobians) {
    using Vec3 = Eigen::Vector3d;
    const double* pose = x[0];
    const double* ka = x[1];
    const double* kb = x[2];
    const Eigen::Map<const Vec3> p(pose);
    const Eigen::Map<const Eigen::Quaterniond> q(pose + 3);
    const Vec3 w = q * p_B + p;
    const bool need_knots = jacobians && (jacobians[1] || jacobians[2]);
    const double u = cylinder_detail::ClosestParameter(P, w);
    const Vec3 d1 = BezierDerivative(P, u);
    // Beyond an end (u* clamped) the segment goes on along the end's tangent line, foot
    // B + lambda B': the residual stays the distance across the tube. The distance to the end
    // point itself grows along the axis (by ~delta / r for a point delta beyond it): points
    // that slid past a knot during a solve gave the lidar a false axial measurement of the
    // pose against the knots, which made the straight tube's axial sigma centimetres while
    // the error grew to metres (issue 6).
    const double lambda = (u > 0 && u < 1) || !(d1.squaredNorm() > 0)
                              ? 0.0
                              : (w - BezierPoint(P, u)).dot(d1) / d1.squaredNorm();
    const Vec3 B = BezierPoint(P, u) + lambda * d1;
    const Vec3 e = w - B;
    const double dist = e.norm();
    const double rho_a = ka[6], rho_b = kb[6];
    residuals[0] = (dist - SegmentRadius(rho_a, rho_b, u)) * inv_sigma;
    if (!jacobians) return;
    const Vec3 n = dist > 1e-12 ? Vec3(e / dist) : Vec3::Zero();
    // du*/dw and du*/dP_i (zero at a clamped end, as in the residual's definition; the
    // foot's lambda is stationary there, so it carries no derivative either).
    const double gp = d1.squaredNorm() - e.dot(BezierSecondDerivative(P, u));
    const bool interior = u > 0 && u < 1 && gp > 0;
    const double slope = rho_b - rho_a;  // d rho / du
    const double g = 1 - u;
    const double db[4] = {-3 * g * g, 3 * g * g - 6 * g * u, 6 * g * u - 3 * u * u, 3 * u * u};
    // dB/dP_i (B = sum (b_i + lambda db_i) P_i).
    const double b[4] = {g * g * g + lambda * db[0], 3 * g * g * u + lambda * db[1],
                         3 * g * u * u + lambda * db[2], u * u * u + lambda * db[3]};
    // dr/dw = (n - slope du/dw) / sigma, du/dw = B' / g'.
    const Vec3 dr_dw = (n - (interior ? slope / gp : 0.0) * d1) * inv_sigma;
    if (jacobians[0]) {
      Eigen::Map<Eigen::Matrix<double, 1, 7>> J(jacobians[0]);
      J.head<3>() = dr_dw.transpose();
      // w = v + 2 s (u x v) + 2 u x (u x v) for q = (u, s), v = p_B (Eigen's product).
      const Vec3 uq = q.vec(), v = p_B;
      const double s = q.w();
      Eigen::Matrix3d vx;
      vx << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
      const Eigen::Matrix3d dw_du = -2 * s * vx + 2 * (uq.dot(v) * Eigen::Matrix3d::Identity() +
                                                       uq * v.transpose() - 2 * v * uq.transpose());
      J.segment<3>(3) = dr_dw.transpose() * dw_du;
      J(6) = dr_dw.dot(2 * uq.cross(v));
    }
    if (need_knots) {
      // dr/dP_i = (-b_i n - slope du/dP_i) / sigma, du/dP_i = -(b_i B' - e db_i) / g'.
      Eigen::Matrix<double, 1, 12> dr_dx = Eigen::Matrix<double, 1, 12>::Zero();
      for (int i = 0; i < 4; ++i) {
        Vec3 dr_dP = -b[i] * n;
        if (interior) dr_dP += slope * (b[i] * d1 - db[i] * e) / gp;
        dr_dx += (dr_dP * inv_sigma).transpose() * dP[i];
      }
      if (jacobians[1]) {
        Eigen::Map<Eigen::Matrix<double, 1, 7>> J(jacobians[1]);
        J.head<6>() = dr_dx.head<6>();
        J(6) = -g * inv_sigma;
      }
      if (jacobians[2]) {
        Eigen::Map<Eigen::Matrix<double, 1, 7>> J(jacobians[2]);
        J.head<6>() = dr_dx.tail<6>();
        J(6) = -u * inv_sigma;
      }
    }
  }

 private:
  // The segment's control points and their Jacobian w.r.t. (r_a, t_a, r_b, t_b) (a 12-wide
  // Jet through the construction). Every point on a segment needs the same ones, so they are
  // memoised per thread, keyed by the 12 knot values themselves (a hit is the bit-identical
  // result of recomputing; thread_local keeps multi-threaded evaluation safe): ~80 points per
  // keyframe share a few segments, and the construction was a third of the factor's cost.
  static void SegmentControlPoints(const double* ka, const double* kb, Eigen::Vector3d P[4],
                                   Eigen::Matrix<double, 3, 12> dP[4]) {
    struct Entry {
      double key[12];
      Eigen::Vector3d P[4];
      Eigen::Matrix<double, 3, 12> dP[4];
      bool valid = false;
    };
    constexpr int kEntries = 64;
    thread_local Entry cache[kEntries];
    double key[12];
    std::copy(ka, ka + 6, key);
    std::copy(kb, kb + 6, key + 6);
    uint64_t h = 1469598103934665603ull;  // FNV-1a over the key's bytes
    for (double k : key) {
      uint64_t bits;
      std::memcpy(&bits, &k, sizeof bits);
      h = (h ^ bits) * 1099511628211ull;
    }
    Entry& e = cache[(h >> 32) % kEntries];
    if (e.valid && std::memcmp(e.key, key, sizeof key) == 0) {
      for (int i = 0; i < 4; ++i) {
        P[i] = e.P[i];
        dP[i] = e.dP[i];
      }
      return;
    }
    using J12 = ceres::Jet<double, 12>;
    using V3 = Eigen::Matrix<J12, 3, 1>;
    V3 raj, taj, rbj, tbj;
    for (int k = 0; k < 3; ++k) {
      raj[k] = J12(ka[k], k);
      taj[k] = J12(ka[3 + k], 3 + k);
      rbj[k] = J12(kb[k], 6 + k);
      tbj[k] = J12(kb[3 + k], 9 + k);
    }
    V3 PJ[4];
    BezierControlPoints<J12>(raj, taj.normalized(), rbj, tbj.normalized(), PJ);
    for (int i = 0; i < 4; ++i) {
      for (int k = 0; k < 3; ++k) {
        P[i][k] = PJ[i][k].a;
        dP[i].row(k) = PJ[i][k].v.transpose();
      }
      e.P[i] = P[i];
      e.dP[i] = dP[i];
    }
    std::memcpy(e.key, key, sizeof key);
    e.valid = true;
  }

  Eigen::Vector3d p_B_;
  double inv_sigma_;
};

}  // namespace tunnelsam

// The per-knot slab cost of the knot fitter (thesis eq. 7.27-7.28, C_r + C_t) and the
// knot position parametrisations (root: r . t = s0; extension: r = r_prev + l r^, eq. 7.33),
// as an autodiff functor (reference) and an analytic ceres::CostFunction (used; the same
// residuals, 5x faster). Internal to frontends/lidar; a header so the Jacobians are tested.
#pragma once

#include <ceres/cost_function.h>
#include <ceres/jet.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <vector>

namespace tunnelsam::knot_fit {

struct SlabPoint {
  Eigen::Vector3d p, n;
  double w = 1;        // curvature weight (eq. 6.19)
  double sigma_r = 1;  // of the radial residual [m]
  double sigma_n = 1;  // of n . t [rad]
};

// Orthonormal basis of the plane perpendicular to t, continuous in t near a fixed `ref`.
template <typename T>
void PlaneBasis(const Eigen::Vector3d& ref, const Eigen::Matrix<T, 3, 1>& t,
                Eigen::Matrix<T, 3, 1>* e1, Eigen::Matrix<T, 3, 1>* e2) {
  const Eigen::Matrix<T, 3, 1> rf = ref.cast<T>();
  *e1 = (rf - t * t.dot(rf)).normalized();
  *e2 = t.cross(*e1);
}

// Root knot position r = s0 t + a e1(t) + b e2(t): r . t = s0 holds exactly (s0 = 0 puts
// the knot at the spine point closest to the sensor, the thesis' r0 . t0 = 0).
struct RootPosition {
  static constexpr int kDim = 2;
  Eigen::Vector3d ref;
  double s0 = 0;
  template <typename T>
  Eigen::Matrix<T, 3, 1> operator()(const T* ab, const Eigen::Matrix<T, 3, 1>& t) const {
    Eigen::Matrix<T, 3, 1> e1, e2;
    PlaneBasis(ref, t, &e1, &e2);
    return t * T(s0) + e1 * ab[0] + e2 * ab[1];
  }
};

// Extension knot r = r_prev + sign l d^, d^ on S^2 (eq. 7.33).
struct ChordPosition {
  static constexpr int kDim = 3;
  Eigen::Vector3d prev;
  double signed_chord = 1;
  template <typename T>
  Eigen::Matrix<T, 3, 1> operator()(const T* d, const Eigen::Matrix<T, 3, 1>&) const {
    return prev.cast<T>() + Eigen::Matrix<T, 3, 1>(d[0], d[1], d[2]).normalized() * T(signed_chord);
  }
};

// C_r + C_t of one knot's slab (eq. 7.27-7.28) as 2 residuals per point, weighted by the
// curvature weight and made robust inside the residual: e -> c sign(e) sqrt(log(1 + e^2/c^2))
// squares to the Cauchy cost, so one solve is a robust M-estimate (a Ceres loss would act
// on the whole block; one block per knot keeps Ceres' per-block overhead out of the loop).
template <typename T>
T Robust(const T& e, double c) {
  using std::log;
  using std::sqrt;
  const T x = e * e / (c * c);
  // e sqrt(log(1 + x) / x), with its series below 1e-8 (smooth through e = 0)
  return x < T(1e-8) ? e * (T(1) - x / T(4)) : e * sqrt(log(T(1) + x) / x);
}

template <class Position>
struct SlabCost {
  const std::vector<SlabPoint>* pts;
  const std::vector<int>* idx;
  double scale;  // Cauchy scale [sigma]
  Position pos;
  template <typename T>
  bool operator()(const T* a, const T* t_raw, const T* rho, T* res) const {
    using Vec3 = Eigen::Matrix<T, 3, 1>;
    const Vec3 t = Vec3(t_raw[0], t_raw[1], t_raw[2]).normalized();
    const Vec3 r = pos(a, t);
    for (size_t k = 0; k < idx->size(); ++k) {
      const SlabPoint& s = (*pts)[(*idx)[k]];
      const double sw = std::sqrt(s.w);
      const Vec3 d = s.p.cast<T>() - r;
      const Vec3 dp = d - t * t.dot(d);
      res[2 * k] = Robust((dp.norm() - rho[0]) / s.sigma_r, scale) * sw;
      res[2 * k + 1] = Robust(s.n.cast<T>().dot(t) / s.sigma_n, scale) * sw;
    }
    return true;
  }
};

// Analytic twin of SlabCost: dr/d(position, t) from a small Jet evaluation of the position
// map once per call, then closed-form per-point derivatives:
//   L = |(I - t t^T)(p - r)|, dL/dr = -u^T, dL/dt = -(t.(p - r)) u^T, u the unit radial
//   direction; d(n.t)/dt = n^T; t = t_raw / |t_raw| contributes (I - t t^T) / |t_raw|;
//   Robust'(e) = 1 / ((1 + x) g), g = Robust(e) / e.
template <class Position>
class SlabCostAnalytic : public ceres::CostFunction {
 public:
  SlabCostAnalytic(const std::vector<SlabPoint>* pts, const std::vector<int>* idx, double scale,
                   const Position& pos)
      : pts_(pts), idx_(idx), scale_(scale), pos_(pos) {
    set_num_residuals(static_cast<int>(2 * idx->size()));
    mutable_parameter_block_sizes()->assign({Position::kDim, 3, 1});
  }

  bool Evaluate(double const* const* params, double* res, double** jac) const override {
    constexpr int kA = Position::kDim;
    using Jet = ceres::Jet<double, kA + 3>;
    const double* a = params[0];
    const Eigen::Vector3d t_raw(params[1][0], params[1][1], params[1][2]);
    const double rho = params[2][0];
    const double tn = t_raw.norm();
    const Eigen::Vector3d t = t_raw / tn;
    const Eigen::Matrix3d N = (Eigen::Matrix3d::Identity() - t * t.transpose()) / tn;
    Jet aj[kA];
    for (int i = 0; i < kA; ++i) aj[i] = Jet(a[i], i);
    const Eigen::Matrix<Jet, 3, 1> tj(Jet(t.x(), kA), Jet(t.y(), kA + 1), Jet(t.z(), kA + 2));
    const Eigen::Matrix<Jet, 3, 1> rj = pos_(aj, tj);
    Eigen::Vector3d r;
    Eigen::Matrix<double, 3, kA> dr_da;
    Eigen::Matrix3d dr_dt;
    for (int k = 0; k < 3; ++k) {
      r[k] = rj[k].a;
      dr_da.row(k) = rj[k].v.template head<kA>().transpose();
      dr_dt.row(k) = rj[k].v.template tail<3>().transpose();
    }
    const Eigen::Matrix3d dr_dtraw = dr_dt * N;
    for (size_t k = 0; k < idx_->size(); ++k) {
      const SlabPoint& s = (*pts_)[(*idx_)[k]];
      const double sw = std::sqrt(s.w);
      const Eigen::Vector3d d = s.p - r;
      const double along = t.dot(d);
      const Eigen::Vector3d dp = d - t * along;
      const double L = dp.norm();
      const double er = (L - rho) / s.sigma_r, en = s.n.dot(t) / s.sigma_n;
      double gr, gn;
      res[2 * k] = RobustWithSlope(er, &gr) * sw;
      res[2 * k + 1] = RobustWithSlope(en, &gn) * sw;
      if (!jac) continue;
      const Eigen::Vector3d u = L > 1e-12 ? Eigen::Vector3d(dp / L) : Eigen::Vector3d::Zero();
      const double fr = gr * sw / s.sigma_r, fn = gn * sw / s.sigma_n;
      if (jac[0]) {
        const Eigen::Matrix<double, 1, kA> g = -u.transpose() * dr_da;
        for (int i = 0; i < kA; ++i)
          jac[0][2 * k * kA + i] = fr * g[i], jac[0][(2 * k + 1) * kA + i] = 0;
      }
      if (jac[1]) {
        const Eigen::RowVector3d gL = -along * u.transpose() * N - u.transpose() * dr_dtraw;
        const Eigen::RowVector3d gN = s.n.transpose() * N;
        for (int i = 0; i < 3; ++i)
          jac[1][6 * k + i] = fr * gL[i], jac[1][6 * k + 3 + i] = fn * gN[i];
      }
      if (jac[2]) jac[2][2 * k] = -fr, jac[2][2 * k + 1] = 0;
    }
    return true;
  }

 private:
  double RobustWithSlope(double e, double* slope) const {
    const double x = e * e / (scale_ * scale_);
    if (x < 1e-8) {
      *slope = 1 - 0.75 * x;
      return e * (1 - x / 4);
    }
    const double g = std::sqrt(std::log1p(x) / x);
    *slope = 1 / ((1 + x) * g);
    return e * g;
  }
  const std::vector<SlabPoint>* pts_;
  const std::vector<int>* idx_;
  double scale_;
  Position pos_;
};

}  // namespace tunnelsam::knot_fit

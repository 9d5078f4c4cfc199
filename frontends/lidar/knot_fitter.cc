#include "frontends/lidar/knot_fitter.h"

#include <ceres/ceres.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>

#include "core/geometry/manifolds.h"
#include "core/geometry/s2.h"
#include "factors/watson_tangent_prior.h"
#include "frontends/lidar/slab_cost.h"
#include "frontends/lidar/watson.h"

namespace tunnelsam {
namespace {

using knot_fit::ChordPosition;
using knot_fit::PlaneBasis;
using knot_fit::RootPosition;
using knot_fit::SlabPoint;

using Clock = std::chrono::steady_clock;
double Ms(Clock::time_point a) {
  return std::chrono::duration<double, std::milli>(Clock::now() - a).count();
}
double Deg(double rad) { return rad * 180.0 / M_PI; }
// A knot's slab is re-selected around its solution (and solved again) when the solution
// moved more than this from the slab's prediction.
constexpr double kReselectShift = 0.1;               // [chords]
constexpr double kReselectAngle = 2.0 * M_PI / 180;  // [rad]
double AngleBetween(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

// Points prepared once per scan.
struct Cloud {
  std::vector<SlabPoint> pts;
};

Cloud Prepare(const ProcessedScan& scan, const KnotFitConfig& c) {
  Cloud cl;
  cl.pts.reserve(scan.points.size());
  for (const ProcessedPoint& q : scan.points) {
    SlabPoint s;
    s.p = q.p.cast<double>();
    s.n = q.n.cast<double>().normalized();
    const double k = q.curvature / c.curvature_tau;
    s.w = std::exp(-k * k);
    const double var_r = static_cast<double>(q.n.dot(q.cov * q.n));
    s.sigma_r = std::sqrt(std::max(0.0, var_r) + c.range_sigma_floor * c.range_sigma_floor);
    s.sigma_n = std::sqrt(double(q.normal_sigma) * q.normal_sigma +
                          c.normal_sigma_floor * c.normal_sigma_floor);
    cl.pts.push_back(s);
  }
  return cl;
}

// Indices of the points with |t . (p - r)| <= half (eq. 7.25), evenly subsampled to `cap`.
std::vector<int> SelectSlab(const Cloud& cl, const Eigen::Vector3d& r, const Eigen::Vector3d& t,
                            double half, int cap, int* total) {
  std::vector<int> idx;
  for (size_t i = 0; i < cl.pts.size(); ++i) {
    if (std::abs(t.dot(cl.pts[i].p - r)) <= half) idx.push_back(static_cast<int>(i));
  }
  *total = static_cast<int>(idx.size());
  if (cap > 0 && static_cast<int>(idx.size()) > cap) {
    std::vector<int> sub(cap);
    for (int k = 0; k < cap; ++k) sub[k] = idx[static_cast<size_t>(k) * idx.size() / cap];
    idx.swap(sub);
  }
  return idx;
}

// Girdle Watson fit of a slab's curvature-weighted normals: mode = smallest-eigenvalue
// eigenvector of the scatter, kappa = D^-1(lambda_0) (eq. 7.17). A VLP-16 with a vertical
// spin axis sees only the side walls a little ahead of and behind it: their normals form a
// partial girdle (two antipodal clusters) whose mode is undetermined within a plane, so the
// fit also reports the spread lambda_1 and the concentration about any given direction.
struct SlabGirdle {
  Eigen::Vector3d mode = Eigen::Vector3d::UnitX();
  double kappa = 0;
  Eigen::Vector3d eigenvalues = Eigen::Vector3d::Zero();  // ascending, normalised scatter
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();      // sum w n n^T / sum w
  bool well_defined = false;                              // lambda_1 >= min spread
  // kappa of a girdle about t: D^-1(mean (n.t)^2); > stop_kappa means the normals are not
  // perpendicular to t (a gate, a blocked tube).
  double KappaAbout(const Eigen::Vector3d& t) const {
    return watson::InverseD(std::clamp(t.dot(scatter * t) / t.squaredNorm(), 1e-9, 1 - 1e-9));
  }
};

SlabGirdle SlabWatson(const Cloud& cl, const std::vector<int>& idx, double min_spread) {
  SlabGirdle g;
  double ws = 0;
  for (int i : idx) {
    g.scatter += cl.pts[i].w * cl.pts[i].n * cl.pts[i].n.transpose();
    ws += cl.pts[i].w;
  }
  if (!(ws > 0)) return g;
  g.scatter /= ws;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(g.scatter);
  g.eigenvalues = es.eigenvalues();
  g.mode = es.eigenvectors().col(0);
  g.kappa = watson::InverseD(std::clamp(g.eigenvalues[0], 1e-9, 1 - 1e-9));
  g.well_defined = g.eigenvalues[1] >= min_spread;
  return g;
}

// C_W (eq. 7.29) on a bare tangent block.
struct TangentWatsonPrior {
  WatsonTangentPrior prior;
  template <typename T>
  bool operator()(const T* t, T* r) const {
    const T knot[7] = {T(0), T(0), T(0), t[0], t[1], t[2], T(0)};
    return prior(knot, r);
  }
};

// An extension knot's prior towards its prediction, the previous knot: its tangent for the
// knot's tangent and chord direction (2 + 2 residuals in the tangent's s2::TangentBasis) and
// its radius.
struct PredictionPrior {
  Eigen::Matrix<double, 3, 2> basis;
  double rho = 0, inv_sigma_dir = 0, inv_sigma_rho = 0;
  template <typename T>
  bool operator()(const T* d, const T* t, const T* r, T* res) const {
    const Eigen::Matrix<T, 2, 1> et =
        basis.transpose().cast<T>() * Eigen::Map<const Eigen::Matrix<T, 3, 1>>(t).normalized();
    const Eigen::Matrix<T, 2, 1> ed =
        basis.transpose().cast<T>() * Eigen::Map<const Eigen::Matrix<T, 3, 1>>(d).normalized();
    res[0] = et[0] * inv_sigma_dir;
    res[1] = et[1] * inv_sigma_dir;
    res[2] = ed[0] * inv_sigma_dir;
    res[3] = ed[1] * inv_sigma_dir;
    res[4] = (r[0] - rho) * inv_sigma_rho;
    return true;
  }
};

struct KnotSolution {
  Knot knot;
  Eigen::Matrix<double, 6, 6> cov = Eigen::Matrix<double, 6, 6>::Identity();
  double rms = 0, inlier_fraction = 0, mode_ratio = 1;
  bool ok = false;
};

// Solves one knot from its slab; `a` is the position block (size Position::kDim), t and rho
// are initial values, updated in place.
template <class Position>
KnotSolution SolveKnot(const Cloud& cl, const std::vector<int>& idx, const Position& pos,
                       const SlabGirdle& wf, const KnotFitConfig& c, double* a, Eigen::Vector3d* t,
                       double* rho, KnotFitStats* stats, const Knot* pred = nullptr) {
  KnotSolution out;
  ceres::Problem::Options po;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  UnitVectorManifold unit;
  auto* cost = new knot_fit::SlabCostAnalytic<Position>(&cl.pts, &idx, c.robust_scale, pos);
  // Data blocks only: the knot's covariance is that of its own slab (the prediction prior
  // below is a regulariser of the fit, not a measurement).
  std::vector<ceres::ResidualBlockId> data_blocks;
  data_blocks.push_back(problem.AddResidualBlock(cost, nullptr, a, t->data(), rho));
  if (Position::kDim == 3 && pred &&
      (c.prediction_sigma_deg > 0 || c.prediction_sigma_radius > 0)) {
    PredictionPrior pp;
    pp.basis = s2::TangentBasis(pred->t);
    pp.rho = pred->rho;
    pp.inv_sigma_dir = c.prediction_sigma_deg > 0 ? 180 / (M_PI * c.prediction_sigma_deg) : 0;
    pp.inv_sigma_rho = c.prediction_sigma_radius > 0 ? 1 / c.prediction_sigma_radius : 0;
    problem.AddResidualBlock(
        new ceres::AutoDiffCostFunction<PredictionPrior, 5, 3, 3, 1>(new PredictionPrior(pp)),
        nullptr, a, t->data(), rho);
  }
  if (c.watson_gamma > 0 && wf.well_defined && wf.kappa < 0) {
    data_blocks.push_back(problem.AddResidualBlock(
        new ceres::AutoDiffCostFunction<TangentWatsonPrior, 3, 3>(
            new TangentWatsonPrior{WatsonTangentPrior(wf.mode, wf.kappa, c.watson_gamma)}),
        nullptr, t->data()));
  }
  problem.SetManifold(t->data(), &unit);
  if (Position::kDim == 3) problem.SetManifold(a, &unit);
  ceres::Solver::Options so;
  so.linear_solver_type =
      ceres::DENSE_NORMAL_CHOLESKY;  // 5x5 normal equations: far cheaper than QR of 2N x 5
  so.max_num_iterations = c.max_iterations;
  so.num_threads = 1;
  so.function_tolerance = 1e-6;
  so.parameter_tolerance = 1e-7;  // ~0.1 mm on a 1 m scale
  so.logging_type = ceres::SILENT;
  ceres::Solver::Summary sum;
  auto residuals = [&](std::vector<double>* er, std::vector<double>* en) {
    const Eigen::Vector3d tu = t->normalized();
    const Eigen::Vector3d r = pos(a, tu);
    er->resize(idx.size());
    en->resize(idx.size());
    for (size_t k = 0; k < idx.size(); ++k) {
      const SlabPoint& s = cl.pts[idx[k]];
      const Eigen::Vector3d d = s.p - r;
      (*er)[k] = ((d - tu * tu.dot(d)).norm() - *rho) / s.sigma_r;
      (*en)[k] = s.n.dot(tu) / s.sigma_n;
    }
  };
  std::vector<double> er, en;
  ceres::Solve(so, &problem, &sum);
  ++stats->solves;
  if (!sum.IsSolutionUsable()) return out;
  t->normalize();
  residuals(&er, &en);
  double wsum = 0, sq = 0;
  int inliers = 0;
  for (size_t k = 0; k < idx.size(); ++k) {
    const double d_m = er[k] * cl.pts[idx[k]].sigma_r;
    if (std::abs(d_m) <= std::max(c.outlier_distance, 3 * cl.pts[idx[k]].sigma_r)) {
      ++inliers;
      sq += d_m * d_m;
      wsum += 1;
    }
  }
  out.inlier_fraction = idx.empty() ? 0 : double(inliers) / idx.size();
  out.rms = wsum > 0 ? std::sqrt(sq / wsum) : 0;
  out.knot.r = pos(a, *t);
  out.knot.t = *t;
  out.knot.rho = *rho;
  out.mode_ratio = wf.well_defined && wf.kappa < 0
                       ? watson::ModeLikelihood(*t, wf.mode, wf.kappa) /
                             watson::ModeLikelihood(wf.mode, wf.mode, wf.kappa)
                       : 1.0;
  // Covariance (eq. 7.38-7.45 in Ceres' tangent spaces), mapped to the knot chart
  // [dr, dt, drho] and scaled by the reduced chi-square when the residuals exceed the
  // sigmas (the thesis scales H^-1 by the final cost).
  const auto tc = Clock::now();
  // The tangent-space Jacobian from Problem::Evaluate and a 5x5 inverse: ceres::Covariance
  // gives the same matrix but costs ~1 ms per knot in set-up (measured), more than the solve.
  constexpr int kA = 2;  // tangent size of the position block (S^2 or R^2)
  ceres::Problem::EvaluateOptions eo;
  eo.parameter_blocks = {a, t->data(), rho};
  eo.residual_blocks = data_blocks;
  eo.apply_loss_function = false;
  eo.num_threads = 1;
  ceres::CRSMatrix crs;
  double cost_now = 0;
  Eigen::Matrix<double, kA + 3, kA + 3> H = Eigen::Matrix<double, kA + 3, kA + 3>::Zero();
  const bool have_jac =
      problem.Evaluate(eo, &cost_now, nullptr, nullptr, &crs) && crs.num_cols == kA + 3;
  if (have_jac) {
    for (int row = 0; row < crs.num_rows; ++row) {
      Eigen::Matrix<double, kA + 3, 1> g = Eigen::Matrix<double, kA + 3, 1>::Zero();
      for (int k = crs.rows[row]; k < crs.rows[row + 1]; ++k) g[crs.cols[k]] = crs.values[k];
      H.noalias() += g * g.transpose();
    }
  }
  const Eigen::LDLT<Eigen::Matrix<double, kA + 3, kA + 3>> ldlt(H);
  if (have_jac && ldlt.info() == Eigen::Success && ldlt.isPositive() &&
      ldlt.vectorD().minCoeff() > 1e-12 * std::max(1.0, ldlt.vectorD().maxCoeff())) {
    const Eigen::Matrix<double, kA + 3, kA + 3> C =
        ldlt.solve(Eigen::Matrix<double, kA + 3, kA + 3>::Identity());
    Eigen::Matrix<double, 6, kA + 3> J = Eigen::Matrix<double, 6, kA + 3>::Zero();
    // dr / d(position tangent) and dr / d(t tangent) by central differences through the
    // manifolds (exact enough for a covariance; the maps are smooth and cheap).
    const double h = 1e-6;
    auto r_at = [&](int k, double step) {  // k < kA: position tangent, else t tangent
      double delta[2] = {0, 0};
      delta[k % kA] = step;
      double a_tmp[3] = {a[0], a[1], Position::kDim == 3 ? a[2] : 0.0};
      Eigen::Vector3d t_tmp = *t;
      if (k >= kA) {
        unit.Plus(t->data(), delta, t_tmp.data());
      } else if (Position::kDim == 3) {
        unit.Plus(a, delta, a_tmp);
      } else {
        a_tmp[0] += delta[0];
        a_tmp[1] += delta[1];
      }
      return Eigen::Vector3d(pos(a_tmp, t_tmp));
    };
    for (int k = 0; k < kA + 2; ++k) {
      J.template block<3, 1>(0, k) = (r_at(k, h) - r_at(k, -h)) / (2 * h);
    }
    J(3, kA) = J(4, kA + 1) = 1;  // same chart (s2::TangentBasis at t)
    J(5, kA + 2) = 1;
    const int dof = static_cast<int>(2 * idx.size()) - (kA + 3);
    const double chi2 = dof > 0 ? 2 * cost_now / dof : 1;
    out.cov = J * C * J.transpose() * std::max(1.0, chi2);
    const Eigen::Vector3d tu = t->normalized();
    out.cov.topLeftCorner<3, 3>() += c.chord * c.chord * tu * tu.transpose();
  }
  stats->ms_covariance += Ms(tc);
  out.ok = true;
  return out;
}

// Algebraic (Kasa) circle fit in the plane of e1, e2 (thesis algorithm 7, eq. 6.25-6.29):
// y^2 + z^2 + f1 y + f2 z + f3 = 0, centre -f/2, radius sqrt(|f12|^2 / 4 - f3). (Eq. 6.29
// prints |f12|^2 / 16, which does not follow from eq. 6.28.) Returns false if degenerate.
bool CircleFit(const Cloud& cl, const std::vector<int>& idx, const Eigen::Vector3d& origin,
               const Eigen::Vector3d& e1, const Eigen::Vector3d& e2, Eigen::Vector2d* centre,
               double* radius, Eigen::Matrix3d* cov_cr = nullptr) {
  Eigen::Matrix3d AtA = Eigen::Matrix3d::Zero();
  Eigen::Vector3d Atb = Eigen::Vector3d::Zero();
  for (int i : idx) {
    const Eigen::Vector3d d = cl.pts[i].p - origin;
    const Eigen::Vector3d row(d.dot(e1), d.dot(e2), 1);
    AtA += row * row.transpose();
    Atb += row * -(row[0] * row[0] + row[1] * row[1]);
  }
  const double wsum = static_cast<double>(idx.size());
  if (!(wsum > 3)) return false;
  const Eigen::LDLT<Eigen::Matrix3d> ldlt(AtA);
  if (ldlt.info() != Eigen::Success) return false;
  const Eigen::Vector3d f = ldlt.solve(Atb);
  const double r2 = f.head<2>().squaredNorm() / 4 - f[2];
  if (!f.allFinite() || !(r2 > 0)) return false;
  *centre = -f.head<2>() / 2;
  *radius = std::sqrt(r2);
  if (cov_cr) {
    // Geometric residual variance -> (centre, radius) through the algebraic fit.
    double sq = 0;
    for (int i : idx) {
      const Eigen::Vector3d d = cl.pts[i].p - origin;
      const double e = (Eigen::Vector2d(d.dot(e1), d.dot(e2)) - *centre).norm() - *radius;
      sq += e * e;
    }
    const double var_geo = sq / std::max(1.0, wsum - 3);
    // algebraic residual ~ 2 rho x geometric residual
    const Eigen::Matrix3d Cf = AtA.inverse() * (4 * r2 * var_geo);
    Eigen::Matrix3d J;  // (cy, cz, rho) w.r.t. f
    J << -0.5, 0, 0, 0, -0.5, 0, f[0] / (4 * *radius), f[1] / (4 * *radius), -0.5 / *radius;
    *cov_cr = J * Cf * J.transpose();
  }
  return true;
}

Eigen::Vector3d Perpendicular(const Eigen::Vector3d& t) {
  const Eigen::Vector3d a =
      std::abs(t.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  return (a - t * t.dot(a)).normalized();
}

// ---- thesis §7.4 -----------------------------------------------------------------------

void FitChain(const Cloud& cl, const KnotFitConfig& c, const Eigen::Vector3d& axis,
              KnotFitResult* res) {
  const double half = c.slab * c.chord;
  auto t0c = Clock::now();
  // Root: slab around the sensor (or the centroid), circle fit for the initial values.
  Eigen::Vector3d centre0 = Eigen::Vector3d::Zero();
  if (!c.root_at_sensor) {
    double ws = 0;
    for (const SlabPoint& s : cl.pts) {
      centre0 += s.w * s.p;
      ws += s.w;
    }
    centre0 /= std::max(ws, 1e-12);
  }
  Eigen::Vector3d t = axis;
  const double s0 = t.dot(centre0);
  int total = 0;
  std::vector<int> idx = SelectSlab(cl, t * s0, t, half, c.max_points_per_knot, &total);
  if (total < c.min_points) {
    res->failure = "root slab has " + std::to_string(total) + " points (< min_points)";
    return;
  }
  SlabGirdle wf = SlabWatson(cl, idx, c.min_girdle_spread);
  res->stats.ms_watson += Ms(t0c);
  const Eigen::Vector3d ref = Perpendicular(t);
  Eigen::Vector3d e1, e2;
  PlaneBasis(ref, t, &e1, &e2);
  Eigen::Vector2d cyz;
  double rho = 0;
  if (!CircleFit(cl, idx, t * s0, e1, e2, &cyz, &rho)) {
    res->failure = "root slab: degenerate circle fit";
    return;
  }
  double ab[2] = {cyz[0], cyz[1]};
  RootPosition rp{ref, s0};
  t0c = Clock::now();
  KnotSolution root = SolveKnot(cl, idx, rp, wf, c, ab, &t, &rho, &res->stats);
  // Re-select the slab with the solved knot and solve again when it moved (the global axis
  // may be off in a bend).
  if (root.ok && (AngleBetween(t, axis) > kReselectAngle ||
                  (root.knot.r - t * s0).norm() > kReselectShift * c.chord)) {
    if (!c.root_at_sensor) rp.s0 = t.dot(root.knot.r);
    idx = SelectSlab(cl, root.knot.r, t, half, c.max_points_per_knot, &total);
    if (total >= c.min_points) root = SolveKnot(cl, idx, rp, wf, c, ab, &t, &rho, &res->stats);
  }
  res->stats.ms_knots += Ms(t0c);
  if (!root.ok || !(rho > 0) || !root.knot.r.allFinite()) {
    res->failure = "root knot did not converge";
    return;
  }
  FittedKnot fk;
  auto fill = [&](FittedKnot* f, int index, const KnotSolution& ks, int n, const SlabGirdle& w) {
    f->index = index;
    f->knot = ks.knot;
    f->covariance = ks.cov;
    f->num_points = n;
    f->inlier_fraction = ks.inlier_fraction;
    f->kappa = w.KappaAbout(ks.knot.t);
    f->watson_mode = w.mode;
    f->mode_ratio = ks.mode_ratio;
    f->rms = ks.rms;
  };
  fill(&fk, 0, root, total, wf);
  std::vector<FittedKnot> fwd{fk}, bwd;
  const double max_jump = c.max_tangent_jump_deg * M_PI / 180;
  for (int dir : {1, -1}) {
    std::vector<FittedKnot>& chain = dir > 0 ? fwd : bwd;
    std::string& stop = dir > 0 ? res->stop_forward : res->stop_backward;
    stop = "max_knots_per_side";
    for (int i = 1; i <= c.max_knots_per_side; ++i) {
      const Knot& prev = chain.empty() ? fk.knot : chain.back().knot;
      const Eigen::Vector3d r_pred = prev.r + dir * c.chord * prev.t;
      auto tw = Clock::now();
      idx = SelectSlab(cl, r_pred, prev.t, half, c.max_points_per_knot, &total);
      if (total < c.min_points) {
        stop = "few points (" + std::to_string(total) + ")";
        break;
      }
      wf = SlabWatson(cl, idx, c.min_girdle_spread);
      res->stats.ms_watson += Ms(tw);
      if (const double k = wf.KappaAbout(prev.t); k > c.stop_kappa) {
        stop = "normals not across the tangent (watson kappa " + std::to_string(k) + ")";
        break;
      }
      auto tk = Clock::now();
      double d[3] = {prev.t.x(), prev.t.y(), prev.t.z()};
      Eigen::Vector3d ti = prev.t;
      double rhoi = prev.rho;
      const ChordPosition cp{prev.r, dir * c.chord};
      KnotSolution ks = SolveKnot(cl, idx, cp, wf, c, d, &ti, &rhoi, &res->stats, &prev);
      // Re-select the slab around the solved knot and solve again when it moved enough to
      // change the slab noticeably.
      if (ks.ok && c.reselect &&
          ((ks.knot.r - r_pred).norm() > kReselectShift * c.chord ||
           AngleBetween(ti, prev.t) > kReselectAngle)) {
        idx = SelectSlab(cl, ks.knot.r, ti, half, c.max_points_per_knot, &total);
        if (total >= c.min_points) {
          ks = SolveKnot(cl, idx, cp, wf, c, d, &ti, &rhoi, &res->stats, &prev);
        }
      }
      res->stats.ms_knots += Ms(tk);
      if (!ks.ok || total < c.min_points) {
        stop = "knot did not converge";
        break;
      }
      const Eigen::Vector3d dn = Eigen::Vector3d(d[0], d[1], d[2]).normalized();
      const double jump = std::max(AngleBetween(ti, prev.t), AngleBetween(dn, prev.t));
      if (ks.mode_ratio < c.min_mode_ratio) {
        stop = "mode likelihood ratio " + std::to_string(ks.mode_ratio);
        break;
      }
      if (jump > max_jump) {
        stop = "tangent jump " + std::to_string(Deg(jump)) + " deg";
        break;
      }
      if (std::abs(rhoi / prev.rho - 1) > c.max_radius_jump) {
        stop = "radius jump " + std::to_string(rhoi) + " m";
        break;
      }
      if (ks.inlier_fraction < c.min_inlier_fraction) {
        stop = "inlier fraction " + std::to_string(ks.inlier_fraction);
        break;
      }
      FittedKnot f;
      fill(&f, dir * i, ks, total, wf);
      chain.push_back(f);
    }
  }
  res->knots.assign(bwd.rbegin(), bwd.rend());
  res->knots.insert(res->knots.end(), fwd.begin(), fwd.end());
}

// ---- thesis §6.4 -----------------------------------------------------------------------

// Minimum eigenvector of the weighted normal scatter (eq. 6.17) and a sandwich covariance
// of it in s2::TangentBasis(axis): first-order perturbation of the eigenvector.
Eigen::Vector3d SegmentAxis(const Cloud& cl, const std::vector<int>& idx,
                            const Eigen::Vector3d& orient, Eigen::Matrix2d* cov) {
  Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
  for (int i : idx) M += cl.pts[i].w * cl.pts[i].n * cl.pts[i].n.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(M);
  Eigen::Vector3d a = es.eigenvectors().col(0);
  if (a.dot(orient) < 0) a = -a;
  if (cov) {
    const Eigen::Matrix<double, 3, 2> B = s2::TangentBasis(a);
    Eigen::Matrix2d num = Eigen::Matrix2d::Zero();
    Eigen::Matrix2d Minv = (B.transpose() * M * B).inverse();  // (lambda_k - lambda_0)^-1
    for (int i : idx) {
      const SlabPoint& s = cl.pts[i];
      const Eigen::Vector2d g = s.w * (B.transpose() * s.n) * s.n.dot(a);
      num += g * g.transpose();
    }
    *cov = Minv * num * Minv;
  }
  return a;
}

void FitSegments(const Cloud& cl, const KnotFitConfig& c, const Eigen::Vector3d& axis,
                 KnotFitResult* res) {
  const double half = 0.5 * c.chord;  // eq. 6.20
  struct Seg {
    Eigen::Vector3d O, a;
    double rho = 0;
    Eigen::Matrix<double, 6, 6> cov = Eigen::Matrix<double, 6, 6>::Identity();
    int n = 0;
    double rms = 0, inliers = 0;
  };
  // Refines one segment initialised at (O, a) (algorithm 8); false if too few points.
  auto refine = [&](Seg* s) {
    int total = 0;
    std::vector<int> idx = SelectSlab(cl, s->O, s->a, half, 0, &total);  // algorithm 4
    s->n = total;
    if (total < c.min_points) return false;
    const Eigen::Vector3d orient = s->a;
    Eigen::Matrix2d cov_a = Eigen::Matrix2d::Identity();
    Eigen::Matrix3d cov_cr = Eigen::Matrix3d::Identity();
    for (int outer = 0; outer < c.segment_iterations; ++outer) {
      for (int inner = 0; inner < c.segment_iterations; ++inner) {  // algorithms 3, 5
        s->a = SegmentAxis(cl, idx, orient, &cov_a);
        const size_t before = idx.size();
        idx.erase(std::remove_if(idx.begin(), idx.end(),
                                 [&](int i) {
                                   return std::abs(cl.pts[i].n.dot(s->a)) >= c.segment_normal_tau;
                                 }),
                  idx.end());
        if (idx.size() == before || static_cast<int>(idx.size()) < c.min_points) break;
      }
      if (static_cast<int>(idx.size()) < c.min_points) return false;
      for (int inner = 0; inner < c.segment_iterations; ++inner) {  // algorithms 6, 7
        Eigen::Vector3d e1, e2;
        PlaneBasis(Perpendicular(s->a), s->a, &e1, &e2);
        Eigen::Vector2d cyz;
        if (!CircleFit(cl, idx, s->O, e1, e2, &cyz, &s->rho, &cov_cr)) return false;
        s->O += e1 * cyz[0] + e2 * cyz[1];  // eq. 6.30
        const size_t before = idx.size();
        idx.erase(std::remove_if(idx.begin(), idx.end(),
                                 [&](int i) {
                                   const Eigen::Vector3d d = cl.pts[i].p - s->O;
                                   const double yz = (d - s->a * s->a.dot(d)).norm();
                                   return std::abs(1 - yz / s->rho) >= c.segment_radius_tau;
                                 }),
                  idx.end());
        if (idx.size() == before || static_cast<int>(idx.size()) < c.min_points) break;
      }
      if (static_cast<int>(idx.size()) < c.min_points) return false;
    }
    // Covariance: centre in the cross-section plane and radius from the circle fit, the
    // axis from the normals; no information along the axis (a segment's origin is set by
    // its construction), given 1 m^2 there.
    Eigen::Vector3d e1, e2;
    PlaneBasis(Perpendicular(s->a), s->a, &e1, &e2);
    Eigen::Matrix<double, 3, 2> E;
    E << e1, e2;
    s->cov.setZero();
    s->cov.topLeftCorner<3, 3>() =
        E * cov_cr.topLeftCorner<2, 2>() * E.transpose() + s->a * s->a.transpose();
    s->cov.block<2, 2>(3, 3) = cov_a;
    s->cov(5, 5) = cov_cr(2, 2);
    s->cov.block<3, 1>(0, 5) = E * cov_cr.block<2, 1>(0, 2);
    s->cov.block<1, 3>(5, 0) = s->cov.block<3, 1>(0, 5).transpose();
    double sq = 0;
    for (int i : idx) {
      const Eigen::Vector3d d = cl.pts[i].p - s->O;
      const double e = (d - s->a * s->a.dot(d)).norm() - s->rho;
      sq += e * e;
    }
    s->rms = std::sqrt(sq / idx.size());
    s->inliers = double(idx.size()) / total;
    return true;
  };
  Seg root;
  root.O = Eigen::Vector3d::Zero();
  root.a = axis;
  auto t0 = Clock::now();
  if (!refine(&root)) {
    res->failure = "root segment has too few points";
    return;
  }
  auto to_knot = [](const Seg& s, int index) {
    FittedKnot f;
    f.index = index;
    f.knot.r = s.O;
    f.knot.t = s.a;
    f.knot.rho = s.rho;
    f.covariance = s.cov;
    f.num_points = s.n;
    f.inlier_fraction = s.inliers;
    f.rms = s.rms;
    return f;
  };
  std::vector<FittedKnot> fwd{to_knot(root, 0)}, bwd;
  for (int dir : {1, -1}) {
    std::string& stop = dir > 0 ? res->stop_forward : res->stop_backward;
    stop = "max_knots_per_side";
    Seg prev = root;
    for (int i = 1; i <= c.max_knots_per_side; ++i) {
      Seg s;
      s.a = prev.a;
      s.O = prev.O + dir * c.chord * prev.a;  // eq. 6.22-6.23
      if (!refine(&s)) {
        stop = "few points (" + std::to_string(s.n) + ")";
        break;
      }
      (dir > 0 ? fwd : bwd).push_back(to_knot(s, dir * i));
      prev = s;
    }
  }
  res->stats.ms_knots += Ms(t0);
  res->knots.assign(bwd.rbegin(), bwd.rend());
  res->knots.insert(res->knots.end(), fwd.begin(), fwd.end());
}

void LabelPoints(const ProcessedScan& scan, const Cloud& cl, const KnotFitConfig& c,
                 KnotFitResult* res) {
  res->labels.assign(scan.points.size(), PointLabel::kUnmapped);
  if (res->knots.empty()) return;
  const double half = c.slab * c.chord;
  for (size_t i = 0; i < cl.pts.size(); ++i) {
    const SlabPoint& s = cl.pts[i];
    double best = 1e300;
    const Knot* k = nullptr;
    for (const FittedKnot& f : res->knots) {
      const double a = std::abs(f.knot.t.dot(s.p - f.knot.r));
      if (a < best) {
        best = a;
        k = &f.knot;
      }
    }
    if (best > half) continue;  // beyond the chain's ends
    const Eigen::Vector3d d = s.p - k->r;
    const double e = (d - k->t * k->t.dot(d)).norm() - k->rho;
    res->labels[i] = std::abs(e) > std::max(c.outlier_distance, 3 * s.sigma_r)
                         ? PointLabel::kObstacle
                         : PointLabel::kWall;
  }
}

}  // namespace

bool KnotFitConfig::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = std::string("knot fit: ") + m;
    return false;
  };
  if (method != "knots" && method != "segments") return fail("method must be knots or segments");
  if (!(chord > 0 && slab > 0)) return fail("need chord > 0 and slab > 0");
  if (max_knots_per_side < 0 || min_points < 6)
    return fail("need max_knots_per_side >= 0, min_points >= 6");
  if (max_points_per_knot != 0 && max_points_per_knot < min_points) {
    return fail("max_points_per_knot must be 0 (all) or >= min_points");
  }
  if (!(curvature_tau > 0 && normal_sigma_floor > 0 && range_sigma_floor > 0 && robust_scale > 0)) {
    return fail("curvature_tau, sigma floors and robust_scale must be > 0");
  }
  if (max_iterations < 1 || segment_iterations < 1) {
    return fail("need max_iterations >= 1, segment_iterations >= 1");
  }
  if (!(watson_gamma >= 0 && min_scan_spread >= 0 && min_girdle_spread >= 0 &&
        min_mode_ratio >= 0 && min_mode_ratio < 1 && max_tangent_jump_deg > 0 &&
        max_radius_jump > 0 && min_inlier_fraction >= 0 && min_inlier_fraction <= 1 &&
        outlier_distance > 0)) {
    return fail("stop thresholds out of range");
  }
  if (!(prediction_sigma_deg >= 0 && prediction_sigma_radius >= 0)) {
    return fail("prediction sigmas must be >= 0 (0: off)");
  }
  if (!(segment_normal_tau > 0 && segment_normal_tau < 1 && segment_radius_tau > 0)) {
    return fail("segment thresholds out of range");
  }
  return true;
}

int KnotFitResult::root() const {
  for (size_t i = 0; i < knots.size(); ++i) {
    if (knots[i].index == 0) return static_cast<int>(i);
  }
  return -1;
}

size_t KnotFitResult::CountLabel(PointLabel l) const {
  return static_cast<size_t>(std::count(labels.begin(), labels.end(), l));
}

Status FitTunnelKnots(const ProcessedScan& scan, const KnotFitConfig& c,
                      const Eigen::Vector3d* axis_hint, KnotFitResult* out) {
  std::string why;
  if (!c.IsValid(&why)) return Status::Error(why);
  KnotFitResult res;
  res.chord = c.chord;
  if (!scan.points.empty() && !scan.points.front().has_normal) {
    res.failure = "planar scan: no normals to fit knots (use its points as cylinder residuals)";
    res.labels.assign(scan.points.size(), PointLabel::kUnmapped);
    *out = std::move(res);
    return Status::Ok();
  }
  const Cloud cl = Prepare(scan, c);
  if (static_cast<int>(cl.pts.size()) < c.min_points) {
    res.failure = "scan has " + std::to_string(cl.pts.size()) + " points (< min_points)";
    res.labels.assign(scan.points.size(), PointLabel::kUnmapped);
    *out = std::move(res);
    return Status::Ok();
  }
  // Global girdle of all normals (curvature-weighted): the initial axis.
  auto t0 = Clock::now();
  std::vector<int> all(cl.pts.size());
  for (size_t i = 0; i < all.size(); ++i) all[i] = static_cast<int>(i);
  const SlabGirdle g = SlabWatson(cl, all, c.min_girdle_spread);
  res.stats.ms_watson += Ms(t0);
  res.axis = g.mode.normalized();
  res.axis_kappa = g.kappa;
  const Eigen::Vector3d orient = axis_hint ? *axis_hint : Eigen::Vector3d::UnitX();
  if (res.axis.dot(orient) < 0) res.axis = -res.axis;
  if (!(g.kappa <= c.stop_kappa) || !(g.eigenvalues[1] >= c.min_scan_spread)) {
    res.failure = "normals are no girdle (kappa " + std::to_string(g.kappa) + ", spread " +
                  std::to_string(g.eigenvalues[1]) + "): no tunnel";
  } else if (c.method == "segments") {
    FitSegments(cl, c, res.axis, &res);
  } else {
    FitChain(cl, c, res.axis, &res);
  }
  t0 = Clock::now();
  LabelPoints(scan, cl, c, &res);
  res.stats.ms_labels = Ms(t0);
  *out = std::move(res);
  return Status::Ok();
}

KnotError CompareKnot(const Knot& k, const KnotChain& truth) {
  KnotError e;
  const SpinePoint sp = truth.ClosestPoint(k.r);
  e.centre = sp.distance;
  e.tangent_deg = Deg(std::acos(std::min(1.0, std::abs(sp.tangent.dot(k.t.normalized())))));
  e.radius_rel = std::abs(k.rho - sp.radius) / sp.radius;
  e.s = sp.s;
  e.beyond_end = sp.beyond_end;
  return e;
}

}  // namespace tunnelsam

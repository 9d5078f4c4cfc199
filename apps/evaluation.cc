#include "apps/evaluation.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <optional>

#include "core/geometry/so3.h"

namespace tunnelsam::app {
namespace {

double Wrap(double a) { return std::remainder(a, 2 * M_PI); }
double Deg(double r) { return r * 180 / M_PI; }

std::vector<double> Abs(std::vector<double> v) {
  for (double& x : v) x = std::abs(x);
  return v;
}

}  // namespace

Status ParseAlignment(const std::string& n, Alignment* out) {
  if (n == "none") {
    *out = Alignment::kNone;
  } else if (n == "first") {
    *out = Alignment::kFirstPose;
  } else if (n == "4dof") {
    *out = Alignment::kFourDof;
  } else if (n == "se3") {
    *out = Alignment::kSe3;
  } else {
    return Status::Error("alignment '" + n + "': expected none, first, 4dof or se3");
  }
  return Status::Ok();
}

Quantiles Summarise(const std::vector<double>& v) {
  Quantiles q;
  q.n = v.size();
  if (v.empty()) return q;
  std::vector<double> a = Abs(v);
  double sq = 0;
  for (double x : a) sq += x * x;
  q.rmse = std::sqrt(sq / a.size());
  std::sort(a.begin(), a.end());
  q.median = a[a.size() / 2];
  q.p95 = a[std::min(a.size() - 1, a.size() * 95 / 100)];
  q.max = a.back();
  return q;
}

Status EvaluateTrajectory(const std::vector<StampedPose>& estimate,
                          const std::vector<GroundTruthState>& truth, const KnotChain& map,
                          const EvaluationConfig& cfg, TrajectoryEvaluation* out) {
  TrajectoryEvaluation ev;
  if (map.size() < 2) return Status::Error("evaluate: the true map has fewer than 2 knots");
  std::vector<Pose> est, tru;
  std::vector<double> times;
  for (const StampedPose& e : estimate) {
    Pose g;
    if (!e.T_W_B.p.allFinite() || !e.T_W_B.q.coeffs().allFinite() ||
        !InterpolateGroundTruth(truth, static_cast<int64_t>(std::llround(e.t * 1e9)), &g)) {
      ++ev.unmatched;
      continue;
    }
    if (!times.empty() && e.t <= times.back()) {
      return Status::Error(
          "evaluate: estimate time stamps not increasing at t = " + std::to_string(e.t) + " s");
    }
    est.push_back(e.T_W_B);
    tru.push_back(g);
    times.push_back(e.t);
  }
  ev.matched = est.size();
  if (est.size() < 3) return Status::Error("evaluate: fewer than 3 poses matched ground truth");
  std::vector<Eigen::Vector3d> pe, pt;
  for (size_t i = 0; i < est.size(); ++i) pe.push_back(est[i].p), pt.push_back(tru[i].p);
  std::vector<double> dist(est.size(), 0.0);
  for (size_t i = 1; i < est.size(); ++i) dist[i] = dist[i - 1] + (pt[i] - pt[i - 1]).norm();
  ev.distance = dist.back();
  auto ate = [&](const Pose& A) {
    std::vector<double> e;
    for (size_t i = 0; i < est.size(); ++i) e.push_back((A * pe[i] - pt[i]).norm());
    return Summarise(e);
  };
  const Pose se3 = AlignSe3(pe, pt), four = AlignFourDof(pe, pt);
  ev.ate_se3 = ate(se3);
  ev.ate_4dof = ate(four);
  switch (cfg.tunnel_alignment) {
    case Alignment::kNone:
      ev.alignment = Pose();
      break;
    case Alignment::kFirstPose:
      ev.alignment = tru.front() * est.front().Inverse();
      break;
    case Alignment::kFourDof:
      ev.alignment = four;
      break;
    case Alignment::kSe3:
      ev.alignment = se3;
      break;
  }
  // Tunnel-frame errors.
  std::vector<double> ax, ys, zs, rs, ps, ws;
  std::optional<double> hint;
  for (size_t i = 0; i < est.size(); ++i) {
    const Pose E = ev.alignment * est[i];
    ClosestPointQuery q;
    q.u_hint = hint;
    const SpinePoint sp = map.ClosestPoint(tru[i].p, q);
    hint = sp.u;
    ClosestPointQuery qe;
    qe.u_hint = sp.u;
    const SpinePoint se = map.ClosestPoint(E.p, qe);
    // Tunnel-relative: each position in the frame A of its own closest spine point, so an
    // axial error (reported separately) does not leak into (y, z) or the attitude in bends
    // and inclines; likewise roll/pitch/yaw relative to G at the estimate's own s.
    const Eigen::Vector3d d = map.FrameA(se.u).transpose() * (E.p - se.position) -
                              map.FrameA(sp.u).transpose() * (tru[i].p - sp.position);
    PoseError pe_i;
    pe_i.t = times[i];
    pe_i.s_true = sp.s;
    pe_i.distance = dist[i];
    pe_i.axial = se.s - sp.s;
    pe_i.y = d.y();
    pe_i.z = d.z();
    const Eigen::Vector3d re = map.LocalAttitude(se.s, E.q.toRotationMatrix());
    const Eigen::Vector3d rt = map.LocalAttitude(sp.s, tru[i].q.toRotationMatrix());
    pe_i.roll = Wrap(re.x() - rt.x());
    pe_i.pitch = Wrap(re.y() - rt.y());
    pe_i.yaw = Wrap(re.z() - rt.z());
    pe_i.position = (E.p - tru[i].p).norm();
    ax.push_back(pe_i.axial);
    ys.push_back(pe_i.y);
    zs.push_back(pe_i.z);
    rs.push_back(Deg(pe_i.roll));
    ps.push_back(Deg(pe_i.pitch));
    ws.push_back(Deg(pe_i.yaw));
    if (dist[i] > 5.0) {
      ev.max_axial_drift_pct =
          std::max(ev.max_axial_drift_pct, 100 * std::abs(ax.back()) / dist[i]);
    }
    ev.errors.push_back(pe_i);
  }
  ev.axial = Summarise(ax);
  ev.y = Summarise(ys);
  ev.z = Summarise(zs);
  ev.roll_deg = Summarise(rs);
  ev.pitch_deg = Summarise(ps);
  ev.yaw_deg = Summarise(ws);
  ev.axial_drift_pct = ev.distance > 0 ? 100 * std::abs(ax.back()) / ev.distance : 0;
  // RPE over travelled distance (alignment-free).
  for (double seg : cfg.rpe_segments) {
    RpeStat r;
    r.segment = seg;
    std::vector<double> et, er;
    size_t j = 0;
    for (size_t i = 0; i < est.size(); ++i) {
      j = std::max(j, i + 1);
      while (j < est.size() && dist[j] - dist[i] < seg) ++j;
      if (j >= est.size()) break;
      const Pose dt = tru[i].Inverse() * tru[j], de = est[i].Inverse() * est[j];
      const Pose e = dt.Inverse() * de;
      et.push_back(e.p.norm());
      er.push_back(Deg(so3::LogQuat(e.q).norm()));
    }
    r.translation = Summarise(et);
    r.rotation_deg = Summarise(er);
    ev.rpe.push_back(r);
  }
  *out = std::move(ev);
  return Status::Ok();
}

std::vector<LocalEstimate> ProjectOntoMap(const std::vector<StampedPose>& estimate,
                                          const KnotChain& map) {
  std::vector<LocalEstimate> out;
  if (map.size() < 2) return out;
  for (const StampedPose& e : estimate) {
    if (!e.T_W_B.p.allFinite()) continue;
    const LocalPosition lp = map.ToLocal(e.T_W_B.p);
    if (lp.beyond_end) continue;
    const Eigen::Vector3d a = map.LocalAttitude(lp.s, e.T_W_B.q.toRotationMatrix());
    out.push_back(
        {static_cast<int64_t>(std::llround(e.t * 1e9)), lp.s, lp.y, lp.z, a.x(), a.y(), a.z()});
  }
  return out;
}

Status EvaluateAxialConsistency(const std::vector<StampedPose>& estimate,
                                const std::vector<LocalEstimate>& local,
                                const std::vector<GroundTruthState>& truth,
                                const KnotChain& true_map, AxialConsistency* out) {
  if (true_map.size() < 2) return Status::Error("evaluate: the true map has fewer than 2 knots");
  std::map<int64_t, double> sigma;
  for (const LocalEstimate& l : local) sigma[l.t_ns] = l.sigma_axial;
  AxialConsistency ac;
  std::optional<Pose> align;
  std::optional<double> hint;
  double nees = 0;
  for (const StampedPose& e : estimate) {
    const int64_t t_ns = std::llround(e.t * 1e9);
    Pose g;
    if (!e.T_W_B.p.allFinite() || !e.T_W_B.q.coeffs().allFinite() ||
        !InterpolateGroundTruth(truth, t_ns, &g)) {
      continue;
    }
    if (!align) {
      const double yaw = so3::ToRollPitchYaw(g.q.toRotationMatrix()).z() -
                         so3::ToRollPitchYaw(e.T_W_B.q.toRotationMatrix()).z();
      Pose R;
      R.q = Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()));
      R.p = g.p - R.q * e.T_W_B.p;
      align = R;
    }
    ClosestPointQuery q;
    q.u_hint = hint;
    const SpinePoint sp = true_map.ClosestPoint(g.p, q);
    hint = sp.u;
    const double err = true_map.FrameA(sp.u).col(0).dot((*align) * e.T_W_B.p - g.p);
    auto it = sigma.find(t_ns);
    const double sa = it == sigma.end() ? NAN : it->second;
    ac.t.push_back(e.t);
    ac.errors.push_back(err);
    ac.sigmas.push_back(sa);
    if (std::isfinite(sa) && sa > 0) {
      ++ac.with_sigma;
      nees += (err / sa) * (err / sa);
      ac.within_3sigma += std::abs(err) <= 3 * sa;
    }
  }
  if (ac.errors.size() < 3) return Status::Error("evaluate: fewer than 3 poses matched");
  ac.error = Summarise(ac.errors);
  if (ac.with_sigma) {
    ac.nees = nees / ac.with_sigma;
    ac.within_3sigma /= ac.with_sigma;
  }
  *out = std::move(ac);
  return Status::Ok();
}

Status EvaluateIntrinsic(const std::vector<LocalEstimate>& estimate,
                         const std::vector<GroundTruthState>& truth, const KnotChain& true_map,
                         IntrinsicEvaluation* out) {
  IntrinsicEvaluation ev;
  if (true_map.size() < 2) return Status::Error("evaluate: the true map has fewer than 2 knots");
  struct Row {
    LocalEstimate e;
    LocalPosition lt;
    Eigen::Vector3d at;
  };
  std::vector<Row> rows;
  for (const LocalEstimate& e : estimate) {
    Pose g;
    if (!std::isfinite(e.s) || !InterpolateGroundTruth(truth, e.t_ns, &g)) continue;
    Row r{e, true_map.ToLocal(g.p), Eigen::Vector3d::Zero()};
    if (r.lt.beyond_end) continue;
    r.at = true_map.LocalAttitude(r.lt.s, g.q.toRotationMatrix());
    rows.push_back(r);
  }
  if (rows.size() < 3) return Status::Error("evaluate: fewer than 3 local estimates matched");
  // The estimated map's s may run against the truth's (it starts from the first scan): then
  // its frames are the truth's turned by pi about the vertical: s and y change sign, yaw
  // shifts by pi, roll and pitch (Euler angles after the yaw) stay. Told by the yaw (the
  // body's heading against the tube, which the lidar measures to a fraction of a degree):
  // its circular mean difference is near 0 or near pi. The travelled s decided it before and
  // failed where the robot hardly moves along the tube (a flight cut at 6 s: rest and climb)
  // or the estimate drifts against the motion (a restart 1.4 m behind).
  double cos_sum = 0;
  for (const Row& r : rows) cos_sum += std::cos(r.e.yaw - r.at.z());
  ev.reversed = cos_sum < 0;
  const double k = ev.reversed ? -1.0 : 1.0;
  std::vector<double> rs, ps, ws;
  double nees = 0;
  for (const Row& r : rows) {
    const double axial = k * (r.e.s - rows[0].e.s) - (r.lt.s - rows[0].lt.s);
    ev.t.push_back(r.e.t_ns * 1e-9);
    ev.axial_errors.push_back(axial);
    ev.y_errors.push_back(k * r.e.y - r.lt.y);
    ev.z_errors.push_back(r.e.z - r.lt.z);
    rs.push_back(Deg(Wrap(r.e.roll - r.at.x())));
    ps.push_back(Deg(Wrap(r.e.pitch - r.at.y())));
    ws.push_back(Deg(Wrap(r.e.yaw + (ev.reversed ? M_PI : 0.0) - r.at.z())));
    if (std::isfinite(r.e.sigma_axial) && r.e.sigma_axial > 0) {
      ++ev.with_sigma;
      nees += (axial / r.e.sigma_axial) * (axial / r.e.sigma_axial);
      ev.within_3sigma += std::abs(axial) <= 3 * r.e.sigma_axial;
    }
  }
  if (ev.with_sigma) {
    ev.axial_nees = nees / ev.with_sigma;
    ev.within_3sigma /= ev.with_sigma;
  }
  ev.y = Summarise(ev.y_errors);
  ev.z = Summarise(ev.z_errors);
  ev.axial = Summarise(ev.axial_errors);
  ev.roll_deg = Summarise(rs);
  ev.pitch_deg = Summarise(ps);
  ev.yaw_deg = Summarise(ws);
  ev.roll_errors = rs;
  ev.pitch_errors = ps;
  ev.yaw_errors = ws;
  ev.valid = true;
  *out = std::move(ev);
  return Status::Ok();
}

MapEvaluation EvaluateMap(const std::vector<Knot>& knots, const std::vector<double>& s,
                          const Pose& A, const KnotChain& truth) {
  MapEvaluation m;
  m.knots = knots.size();
  std::vector<double> rad, dist, inc, inc_est, s_true;
  auto elevation = [](const Eigen::Vector3d& t) { return std::asin(std::clamp(t.z(), -1.0, 1.0)); };
  for (size_t i = 0; i < knots.size(); ++i) {
    const Knot& k = knots[i];
    const Eigen::Vector3d r = A * k.r, t = (A.q * k.t).normalized();
    const SpinePoint sp = truth.ClosestPoint(r);
    if (sp.beyond_end) {
      ++m.outside;
      continue;
    }
    rad.push_back(100 * (k.rho - sp.radius) / sp.radius);
    dist.push_back(sp.distance);
    const double sign = t.dot(sp.tangent) < 0 ? -1.0 : 1.0;  // a knot may point backwards
    inc_est.push_back(elevation(sign * t));
    s_true.push_back(sp.s);
    inc.push_back(Deg(inc_est.back() - elevation(sp.tangent)));
    m.per_knot.push_back({i < s.size() ? s[i] : NAN, sp.s, rad.back(), dist.back(), inc.back()});
  }
  m.radius_pct = Summarise(rad);
  m.spine_distance = Summarise(dist);
  m.inclination_deg = Summarise(inc);
  // Best shift by a 1 cm grid search (the profile is piecewise smooth; a few hundred
  // evaluations of ~100 knots). Along a straight tube every shift fits alike: the smallest
  // shift whose fit is within kShapeTolerance of the best is taken, so a map without a bend
  // reports 0 and its plain inclination error.
  const double s_lo = truth.ArcLength(truth.front_id()), s_hi = truth.ArcLength(truth.back_id());
  auto errors_at = [&](double d) {
    std::vector<double> e;
    for (size_t i = 0; i < inc_est.size(); ++i) {
      const double s = s_true[i] + d;
      if (s >= s_lo && s <= s_hi) {
        e.push_back(Deg(inc_est[i] - elevation(truth.AtArcLength(s).tangent)));
      }
    }
    // Only shifts that keep nine tenths of the knots compare like with like.
    return e.size() * 10 >= inc_est.size() * 9 ? e : std::vector<double>();
  };
  const int steps = static_cast<int>(100 * MapEvaluation::kMaxProfileShift);
  std::vector<std::pair<double, double>> fits;  // (shift, RMSE)
  double best = std::numeric_limits<double>::infinity();
  for (int step = -steps; step <= steps; ++step) {
    const std::vector<double> e = errors_at(0.01 * step);
    if (e.empty()) continue;
    const double rms = Summarise(e).rmse;
    fits.emplace_back(0.01 * step, rms);
    best = std::min(best, rms);
  }
  bool found = false;
  for (const auto& [d, rms] : fits) {
    if (rms > best + MapEvaluation::kShapeTolerance) continue;
    if (!found || std::abs(d) < std::abs(m.profile_shift_m)) m.profile_shift_m = d;
    found = true;
  }
  const std::vector<double> best_errors =
      found ? errors_at(m.profile_shift_m) : std::vector<double>();
  m.inclination_shape_deg = Summarise(best_errors);
  return m;
}

}  // namespace tunnelsam::app

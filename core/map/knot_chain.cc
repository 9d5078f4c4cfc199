#include "core/map/knot_chain.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <sstream>

#include "core/geometry/so3.h"
#include "core/map/bezier_segment.h"

namespace tunnelsam {
namespace {

constexpr double kGlX[4] = {0.1834346424956498, 0.5255324099163290, 0.7966664774136267,
                            0.9602898564975363};
constexpr double kGlW[4] = {0.3626837833783620, 0.3137066458778873, 0.2223810344533745,
                            0.1012285362903763};

// 8-point Gauss-Legendre of g over [a, b].
template <class F>
double Gauss8(const F& g, double a, double b) {
  const double c = 0.5 * (a + b), h = 0.5 * (b - a);
  double sum = 0;
  for (int i = 0; i < 4; ++i) sum += kGlW[i] * (g(c - h * kGlX[i]) + g(c + h * kGlX[i]));
  return sum * h;
}

// Adaptive Gauss-Legendre: bisect until the halves agree with the whole to tol.
template <class F>
double AdaptiveGauss(const F& g, double a, double b, double whole, double tol, int depth) {
  const double m = 0.5 * (a + b);
  const double left = Gauss8(g, a, m), right = Gauss8(g, m, b);
  if (depth <= 0 || std::abs(left + right - whole) <= tol) return left + right;
  return AdaptiveGauss(g, a, m, left, 0.5 * tol, depth - 1) +
         AdaptiveGauss(g, m, b, right, 0.5 * tol, depth - 1);
}

bool AllFinite(const Knot& k) { return k.r.allFinite() && k.t.allFinite() && std::isfinite(k.rho); }

std::string Vec(const Eigen::Vector3d& v) {
  std::ostringstream os;
  os << "(" << v.x() << ", " << v.y() << ", " << v.z() << ")";
  return os.str();
}

}  // namespace

bool MapConfig::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(chord > 0 && std::isfinite(chord))) return fail("map.chord must be > 0");
  if (!(chord_tolerance > 0 && chord_tolerance < 1)) {
    return fail("map.chord_tolerance must be in (0, 1)");
  }
  if (!(alpha_p >= 0 && alpha_o >= 0 && alpha_p + alpha_o > 0)) {
    return fail("map.alpha_p, map.alpha_o must be >= 0 and not both 0");
  }
  if (!(ambiguity_tolerance >= 0)) return fail("map.ambiguity_tolerance must be >= 0");
  if (samples_per_segment < 2 || samples_per_segment > 1000) {
    return fail("map.samples_per_segment must be in [2, 1000]");
  }
  return true;
}

// ---------------- Segment ----------------

Eigen::Vector3d KnotChain::Segment::Point(double f) const { return BezierPoint(P, f); }
Eigen::Vector3d KnotChain::Segment::D1(double f) const { return BezierDerivative(P, f); }
Eigen::Vector3d KnotChain::Segment::D2(double f) const { return BezierSecondDerivative(P, f); }
double KnotChain::Segment::LengthTo(double f) const {
  if (f <= 0) return 0;
  const auto speed = [this](double x) { return D1(x).norm(); };
  return AdaptiveGauss(speed, 0, f, Gauss8(speed, 0, f), 1e-13, 12);
}

KnotChain::Segment KnotChain::MakeSegment(const Knot& a, const Knot& b) const {
  // Control points as eq. 7.2-7.3 build them, one cubic per segment (docs/MAP.md).
  Segment s;
  BezierControlPoints<double>(a.r, a.t, b.r, b.t, s.P);
  s.rho0 = a.rho;
  s.rho1 = b.rho;
  s.centre = 0.25 * (s.P[0] + s.P[1] + s.P[2] + s.P[3]);
  for (const Eigen::Vector3d& P : s.P)
    s.bound_radius = std::max(s.bound_radius, (P - s.centre).norm());
  s.length = s.LengthTo(1.0);
  return s;
}

// ---------------- KnotChain ----------------

KnotChain::KnotChain(MapConfig config) : config_(config) {}

Status KnotChain::CheckNeighbour(const Knot& from, const Knot& to, const char* what) const {
  const Eigen::Vector3d d = to.r - from.r;
  const double l = d.norm();
  if (std::abs(l / config_.chord - 1) > config_.chord_tolerance) {
    std::ostringstream os;
    os << what << ": chord " << l << " m is not within " << config_.chord_tolerance * 100
       << " % of the nominal " << config_.chord << " m";
    return Status::Error(os.str());
  }
  const Eigen::Vector3d c = d / l;
  if (from.t.dot(c) <= 0 || to.t.dot(c) <= 0) {
    return Status::Error(std::string(what) + ": knot tangents " + Vec(from.t) + ", " + Vec(to.t) +
                         " do not point along the chord " + Vec(c));
  }
  return Status::Ok();
}

namespace {
Status CheckKnot(const Knot& k) {
  if (!AllFinite(k)) return Status::Error("knot has non-finite values");
  if (std::abs(k.t.norm() - 1) > 1e-6) {
    return Status::Error("knot tangent " + Vec(k.t) + " is not a unit vector");
  }
  if (!(k.rho > 0)) return Status::Error("knot radius must be > 0");
  return Status::Ok();
}
}  // namespace

Status KnotChain::PushBack(const Knot& k) {
  if (Status st = CheckKnot(k); !st.ok()) return st;
  if (!knots_.empty()) {
    if (Status st = CheckNeighbour(knots_.back(), k, "PushBack"); !st.ok()) return st;
    segments_.push_back(MakeSegment(knots_.back(), k));
    cum_s_.push_back(cum_s_.back() + segments_.back().length);
  } else {
    cum_s_.push_back(0.0);
  }
  knots_.push_back(k);
  return Status::Ok();
}

Status KnotChain::PushFront(const Knot& k) {
  if (Status st = CheckKnot(k); !st.ok()) return st;
  if (knots_.empty()) return PushBack(k);
  if (Status st = CheckNeighbour(k, knots_.front(), "PushFront"); !st.ok()) return st;
  segments_.push_front(MakeSegment(k, knots_.front()));
  cum_s_.push_front(cum_s_.front() - segments_.front().length);
  knots_.push_front(k);
  --front_id_;
  return Status::Ok();
}

Status KnotChain::SetKnot(int id, const Knot& k) { return SetKnots({{id, k}}); }

Status KnotChain::SetKnots(const std::map<int, Knot>& ks) {
  std::deque<Knot> next = knots_;
  for (const auto& [id, k] : ks) {
    if (id < front_id() || id > back_id()) {
      return Status::Error("SetKnots: no knot with id " + std::to_string(id));
    }
    if (Status st = CheckKnot(k); !st.ok()) {
      return Status::Error("SetKnots: knot " + std::to_string(id) + ": " + st.message());
    }
    next[id - front_id_] = k;
  }
  // Every segment with a changed end, against the new values on both sides.
  std::vector<int> segs;
  for (const auto& [id, k] : ks) {
    const int i = id - front_id_;
    if (i > 0 && (segs.empty() || segs.back() != i - 1)) segs.push_back(i - 1);
    if (i + 1 < static_cast<int>(next.size())) segs.push_back(i);
  }
  for (int j : segs) {
    const std::string what = "SetKnots (knots " + std::to_string(front_id_ + j) + ", " +
                             std::to_string(front_id_ + j + 1) + ")";
    if (Status st = CheckNeighbour(next[j], next[j + 1], what.c_str()); !st.ok()) return st;
  }
  knots_ = std::move(next);
  for (int j : segs) segments_[j] = MakeSegment(knots_[j], knots_[j + 1]);
  RebuildArcLengths();
  return Status::Ok();
}

void KnotChain::RebuildArcLengths() {
  // s = 0 at knot id 0 (or at the front knot if id 0 is not in the chain).
  std::deque<double> s(knots_.size(), 0.0);
  for (size_t i = 1; i < knots_.size(); ++i) s[i] = s[i - 1] + segments_[i - 1].length;
  const int zero = std::clamp(-front_id_, 0, static_cast<int>(knots_.size()) - 1);
  const double off = s.empty() ? 0.0 : s[zero];
  for (double& v : s) v -= off;
  cum_s_ = std::move(s);
}

std::pair<int, double> KnotChain::Locate(double u) const {
  const int nseg = static_cast<int>(segments_.size());
  const double x = std::clamp(u - front_id_, 0.0, static_cast<double>(nseg));
  int i = std::min(static_cast<int>(std::floor(x)), nseg - 1);
  return {i, x - i};
}

Eigen::Vector3d KnotChain::Position(double u) const {
  if (segments_.empty()) return knots_.empty() ? Eigen::Vector3d::Zero() : knots_[0].r;
  auto [i, f] = Locate(u);
  return segments_[i].Point(f);
}
Eigen::Vector3d KnotChain::Derivative(double u) const {
  if (segments_.empty()) return knots_.empty() ? Eigen::Vector3d::UnitX() : knots_[0].t;
  auto [i, f] = Locate(u);
  return segments_[i].D1(f);
}
Eigen::Vector3d KnotChain::SecondDerivative(double u) const {
  if (segments_.empty()) return Eigen::Vector3d::Zero();
  auto [i, f] = Locate(u);
  return segments_[i].D2(f);
}
Eigen::Vector3d KnotChain::Tangent(double u) const { return Derivative(u).normalized(); }
double KnotChain::Radius(double u) const {
  if (segments_.empty()) return knots_.empty() ? 0.0 : knots_[0].rho;
  auto [i, f] = Locate(u);
  return SegmentRadius(segments_[i].rho0, segments_[i].rho1, f);
}
double KnotChain::Curvature(double u) const {
  const Eigen::Vector3d d1 = Derivative(u), d2 = SecondDerivative(u);
  const double n = d1.norm();
  return d1.cross(d2).norm() / (n * n * n);
}

SpinePoint KnotChain::At(double u) const {
  SpinePoint p;
  p.u = std::clamp(u, static_cast<double>(front_id()), static_cast<double>(back_id()));
  p.s = ArcLength(p.u);
  p.position = Position(p.u);
  p.tangent = Tangent(p.u);
  p.radius = Radius(p.u);
  return p;
}

double KnotChain::ArcLength(double u) const {
  if (segments_.empty()) return 0.0;
  auto [i, f] = Locate(u);
  return cum_s_[i] + segments_[i].LengthTo(f);
}

double KnotChain::ParameterAtArcLength(double s) const {
  if (segments_.empty()) return front_id_;
  if (s <= cum_s_.front()) return front_id_;
  if (s >= cum_s_.back()) return back_id();
  const int i =
      static_cast<int>(std::upper_bound(cum_s_.begin(), cum_s_.end(), s) - cum_s_.begin()) - 1;
  const Segment& seg = segments_[i];
  const double target = s - cum_s_[i];
  double lo = 0, hi = 1, f = target / seg.length;
  for (int it = 0; it < 50; ++it) {
    const double err = seg.LengthTo(f) - target;
    if (std::abs(err) < 1e-13) break;
    (err > 0 ? hi : lo) = f;
    double next = f - err / seg.D1(f).norm();
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    f = next;
  }
  return front_id_ + i + f;
}

double KnotChain::RefineClosest(const Eigen::Vector3d& q, double lo, double hi) const {
  // g(u) = (B(u) - q) . B'(u) changes sign at a local minimum of |B(u) - q|. B' jumps in
  // length (not direction) at knots, so the sign of g is continuous and bisection is safe.
  auto g = [&](double u) { return (Position(u) - q).dot(Derivative(u)); };
  const double glo = g(lo), ghi = g(hi);
  if (glo >= 0) return lo;  // increasing over the bracket: minimum at its left end
  if (ghi <= 0) return hi;
  double u = 0.5 * (lo + hi);
  for (int it = 0; it < 100; ++it) {
    const Eigen::Vector3d e = Position(u) - q, d1 = Derivative(u);
    const double gv = e.dot(d1);
    (gv < 0 ? lo : hi) = u;
    const double gp = d1.squaredNorm() + e.dot(SecondDerivative(u));
    double next = gp > 0 ? u - gv / gp : 0.5 * (lo + hi);
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    if (std::abs(next - u) < 1e-15 || hi - lo < 1e-15) return next;
    u = next;
  }
  return u;
}

void KnotChain::CollectMinima(const Eigen::Vector3d& q, int seg_lo, int seg_hi,
                              std::vector<double>* us) const {
  // Seeds on one grid over segments [seg_lo, seg_hi) (K per segment), local minima of the
  // sampled distance, each refined inside its bracket of neighbouring samples (which may
  // span two segments).
  const int K = config_.samples_per_segment;
  const int n = (seg_hi - seg_lo) * K;
  const double u0 = front_id_ + seg_lo;
  std::vector<double> d2(n + 1);
  for (int j = 0; j <= n; ++j) d2[j] = (Position(u0 + double(j) / K) - q).squaredNorm();
  for (int j = 0; j <= n; ++j) {
    if ((j > 0 && d2[j] > d2[j - 1]) || (j < n && d2[j] > d2[j + 1])) continue;
    const double lo = u0 + std::max(0, j - 1) / double(K);
    const double hi = u0 + std::min(n, j + 1) / double(K);
    us->push_back(RefineClosest(q, lo, hi));
  }
}

std::vector<SpinePoint> KnotChain::CandidatesFromParameters(const Eigen::Vector3d& q,
                                                            std::vector<double> us) const {
  std::vector<SpinePoint> out;
  std::sort(us.begin(), us.end());
  for (double u : us) {
    if (!out.empty() && u - out.back().u < 1e-7) continue;  // same minimum, two seeds
    SpinePoint p = At(u);
    p.distance = (q - p.position).norm();
    const double along = (q - p.position).dot(p.tangent);
    p.beyond_end = (p.u <= front_id_ && along < -1e-9) || (p.u >= back_id() && along > 1e-9);
    out.push_back(p);
  }
  return out;
}

std::vector<SpinePoint> KnotChain::ClosestCandidates(const Eigen::Vector3d& q) const {
  if (knots_.empty()) return {};
  if (segments_.empty()) {
    SpinePoint p = At(front_id_);
    p.distance = (q - p.position).norm();
    p.beyond_end = true;
    return {p};
  }
  std::vector<double> us;
  CollectMinima(q, 0, static_cast<int>(segments_.size()), &us);
  return CandidatesFromParameters(q, std::move(us));
}

std::vector<SpinePoint> KnotChain::NearCandidates(const Eigen::Vector3d& q) const {
  if (segments_.size() < 8) return ClosestCandidates(q);
  // A segment lies inside the bounding sphere of its control points; segments whose sphere
  // is farther than the nearest knot (plus the tie tolerance) cannot hold a closest point.
  double ub = 1e300;
  for (const Knot& k : knots_) ub = std::min(ub, (k.r - q).norm());
  ub += config_.ambiguity_tolerance + 1e-9;
  std::vector<double> us;
  const int nseg = static_cast<int>(segments_.size());
  for (int i = 0; i < nseg;) {
    if ((segments_[i].centre - q).norm() - segments_[i].bound_radius > ub) {
      ++i;
      continue;
    }
    int j = i;
    while (j < nseg && (segments_[j].centre - q).norm() - segments_[j].bound_radius <= ub) ++j;
    CollectMinima(q, i, j, &us);
    i = j;
  }
  return CandidatesFromParameters(q, std::move(us));
}

namespace {

// Picks among candidates: bounds, then ties within tol, then the hint.
SpinePoint Choose(std::vector<SpinePoint> c, const ClosestPointQuery& query, double tol,
                  const std::function<SpinePoint(double)>& at_bound) {
  std::vector<SpinePoint> kept;
  for (const SpinePoint& p : c) {
    if (query.u_min && p.u < *query.u_min - 1e-12) continue;
    if (query.u_max && p.u > *query.u_max + 1e-12) continue;
    kept.push_back(p);
  }
  if (kept.empty()) {
    // No local minimum inside the bounds: the restricted minimum lies on a bound.
    if (query.u_min) kept.push_back(at_bound(*query.u_min));
    if (query.u_max) kept.push_back(at_bound(*query.u_max));
    if (kept.empty()) return SpinePoint{};
  }
  double dmin = kept[0].distance;
  for (const SpinePoint& p : kept) dmin = std::min(dmin, p.distance);
  std::vector<SpinePoint> ties;
  for (const SpinePoint& p : kept) {
    if (p.distance <= dmin + tol) ties.push_back(p);
  }
  size_t best = 0;
  for (size_t i = 0; i < ties.size(); ++i) {
    if (query.u_hint) {
      if (std::abs(ties[i].u - *query.u_hint) < std::abs(ties[best].u - *query.u_hint)) best = i;
    } else if (ties[i].distance < ties[best].distance) {
      best = i;
    }
  }
  SpinePoint r = ties[best];
  r.num_candidates = static_cast<int>(ties.size());
  r.ambiguous = ties.size() > 1 && !query.u_hint;
  return r;
}

}  // namespace

SpinePoint KnotChain::ClosestPoint(const Eigen::Vector3d& q, const ClosestPointQuery& query) const {
  auto at_bound = [&](double u) {
    SpinePoint p = At(u);
    p.distance = (q - p.position).norm();
    return p;
  };
  // Bounds may exclude the nearest region, so they need every local minimum.
  const bool bounded = query.u_min || query.u_max;
  return Choose(bounded ? ClosestCandidates(q) : NearCandidates(q), query,
                config_.ambiguity_tolerance, at_bound);
}

std::vector<SpinePoint> KnotChain::ClosestPointsOrdered(
    const std::vector<Eigen::Vector3d>& qs) const {
  const size_t n = qs.size();
  std::vector<std::vector<SpinePoint>> cands(n);
  std::vector<SpinePoint> out(n);
  std::vector<bool> fixed(n, false);
  for (size_t i = 0; i < n; ++i) {
    cands[i] = ClosestCandidates(qs[i]);
    out[i] = ClosestPoint(qs[i]);
    fixed[i] = !out[i].ambiguous;
  }
  // Resolve ties against the nearest resolved neighbours until nothing changes.
  for (bool changed = true; changed;) {
    changed = false;
    for (size_t i = 0; i < n; ++i) {
      if (fixed[i]) continue;
      ClosestPointQuery query;
      for (size_t j = i; j-- > 0;) {
        if (fixed[j]) {
          query.u_min = out[j].u;
          break;
        }
      }
      for (size_t j = i + 1; j < n; ++j) {
        if (fixed[j]) {
          query.u_max = out[j].u;
          break;
        }
      }
      auto at_bound = [&](double u) {
        SpinePoint p = At(u);
        p.distance = (qs[i] - p.position).norm();
        return p;
      };
      SpinePoint p = Choose(cands[i], query, config_.ambiguity_tolerance, at_bound);
      if (!p.ambiguous) {
        out[i] = p;
        fixed[i] = true;
        changed = true;
      }
    }
  }
  return out;
}

double KnotChain::ClosestParameterLocal(const Eigen::Vector3d& q, double u) const {
  if (segments_.empty()) return front_id_;
  const double lo = front_id_, hi = back_id();
  u = std::clamp(u, lo, hi);
  for (int it = 0; it < 30; ++it) {
    auto [i, f] = Locate(u);
    const Segment& seg = segments_[i];
    const Eigen::Vector3d e = seg.Point(f) - q, d1 = seg.D1(f);
    double gp = d1.squaredNorm() + e.dot(seg.D2(f));
    if (gp <= 0) gp = d1.squaredNorm();
    const double du = std::clamp(-e.dot(d1) / gp, -0.5, 0.5);
    const double next = std::clamp(u + du, lo, hi);
    if (std::abs(next - u) < 1e-13) return next;
    u = next;
  }
  return u;
}

double KnotChain::KnotDistance(const Knot& a, const Knot& b, double alpha_p, double alpha_o) {
  return alpha_p * (a.r - b.r).norm() + alpha_o * (1 - std::abs(a.t.dot(b.t)));
}

SpinePoint KnotChain::ClosestToKnot(const Knot& k, const ClosestPointQuery& query) const {
  if (knots_.empty()) return SpinePoint{};
  auto metric = [&](double u) {
    Knot on;
    on.r = Position(u);
    on.t = Tangent(u);
    return KnotDistance(on, k, config_.alpha_p, config_.alpha_o);
  };
  // Derivative-free: sample, then golden-section search around each sampled minimum.
  const int K = config_.samples_per_segment;
  const int n = std::max<int>(1, segments_.size()) * K;
  const double span = std::max(1.0, double(segments_.size()));
  std::vector<double> m(n + 1);
  for (int i = 0; i <= n; ++i) m[i] = metric(front_id_ + span * i / n);
  std::vector<SpinePoint> cands;
  const double gr = (std::sqrt(5.0) - 1) / 2;
  for (int i = 0; i <= n; ++i) {
    if ((i > 0 && m[i] > m[i - 1]) || (i < n && m[i] > m[i + 1])) continue;
    double a = front_id_ + span * std::max(0, i - 1) / n;
    double b = front_id_ + span * std::min(n, i + 1) / n;
    double x1 = b - gr * (b - a), x2 = a + gr * (b - a);
    double f1 = metric(x1), f2 = metric(x2);
    for (int it = 0; it < 80 && b - a > 1e-12; ++it) {
      if (f1 < f2) {
        b = x2;
        x2 = x1;
        f2 = f1;
        x1 = b - gr * (b - a);
        f1 = metric(x1);
      } else {
        a = x1;
        x1 = x2;
        f1 = f2;
        x2 = a + gr * (b - a);
        f2 = metric(x2);
      }
    }
    const double u = 0.5 * (a + b);
    if (!cands.empty() && std::abs(cands.back().u - u) < 1e-7) continue;
    SpinePoint p = At(u);
    p.distance = metric(u);  // the knot metric, not a Euclidean distance
    cands.push_back(p);
  }
  auto at_bound = [&](double u) {
    SpinePoint p = At(u);
    p.distance = metric(u);
    return p;
  };
  return Choose(cands, query, config_.ambiguity_tolerance, at_bound);
}

Eigen::Matrix3d KnotChain::FrameA(double u) const {
  const Eigen::Vector3d x = Tangent(u);
  Eigen::Vector3d y = x.cross(GravityDirection());
  if (y.norm() < 1e-9) {
    const Eigen::Vector3d ey = Eigen::Vector3d::UnitY();
    y = ey - ey.dot(x) * x;
  }
  y.normalize();
  Eigen::Matrix3d A;
  A.col(0) = x;
  A.col(1) = y;
  A.col(2) = x.cross(y);
  return A;
}

Eigen::Matrix3d KnotChain::FrameG(double u) const {
  const Eigen::Matrix3d A = FrameA(u);
  Eigen::Matrix3d G;
  G.col(1) = A.col(1);
  G.col(2) = -GravityDirection();
  G.col(0) = G.col(1).cross(G.col(2));
  return G;
}

LocalPosition KnotChain::ToLocal(const Eigen::Vector3d& p_W, const ClosestPointQuery& query) const {
  const SpinePoint c = ClosestPoint(p_W, query);
  const Eigen::Matrix3d A = FrameA(c.u);
  const Eigen::Vector3d d = p_W - c.position;
  LocalPosition l;
  l.s = c.s;
  l.axial_offset = d.dot(A.col(0));
  l.y = d.dot(A.col(1));
  l.z = d.dot(A.col(2));
  l.ambiguous = c.ambiguous;
  l.beyond_end = c.beyond_end;
  return l;
}

Eigen::Vector3d KnotChain::FromLocal(double s, double y, double z) const {
  const double u = ParameterAtArcLength(s);
  const Eigen::Matrix3d A = FrameA(u);
  return Position(u) + y * A.col(1) + z * A.col(2);
}

Eigen::Vector3d KnotChain::LocalAttitude(double s, const Eigen::Matrix3d& R_W_B) const {
  const Eigen::Matrix3d G = FrameG(ParameterAtArcLength(s));
  return so3::ToRollPitchYaw(G.transpose() * R_W_B);
}

Eigen::Matrix3d KnotChain::FromLocalAttitude(double s, const Eigen::Vector3d& rpy) const {
  return FrameG(ParameterAtArcLength(s)) * so3::FromRollPitchYaw(rpy);
}

std::optional<RayHit> KnotChain::IntersectRay(const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                                              double max_range,
                                              std::optional<double> u_origin) const {
  if (segments_.empty() || !o.allFinite() || !d.allFinite() || !(max_range > 0)) {
    return std::nullopt;
  }
  // Signed wall function f = |q - B(u*)| - rho(u*) (< 0 inside), marched with steps of a
  // fraction of |f| (sphere tracing; |f| is the wall distance for a straight tube and close
  // to it while the bend radius is much larger than the tunnel's), then bisected.
  double u = u_origin ? *u_origin : ClosestPoint(o).u;
  bool beyond = false;
  auto wall = [&](double lambda, double* u_io) {
    const Eigen::Vector3d q = o + lambda * d;
    *u_io = ClosestParameterLocal(q, *u_io);
    const Eigen::Vector3d b = Position(*u_io);
    const double along = (q - b).dot(Tangent(*u_io));
    beyond = (*u_io <= front_id_ && along < -1e-9) || (*u_io >= back_id() && along > 1e-9);
    return (q - b).norm() - Radius(*u_io);
  };
  double f = wall(0, &u);
  if (beyond) return std::nullopt;
  const double sign0 = f < 0 ? -1.0 : 1.0;
  double lam = 0;
  for (int it = 0; it < 100000; ++it) {
    double next = std::min(max_range, lam + std::max(0.8 * std::abs(f), 1e-6));
    double un = u;
    const double fn = wall(next, &un);
    if (beyond) return std::nullopt;
    if (fn * sign0 <= 0) {
      double a = lam, b = next, ua = u;
      for (int k = 0; k < 100 && b - a > 1e-12; ++k) {
        const double m = 0.5 * (a + b);
        double um = ua;
        if (wall(m, &um) * sign0 > 0) {
          a = m;
          ua = um;
        } else {
          b = m;
        }
      }
      RayHit hit;
      hit.range = 0.5 * (a + b);
      double uh = ua;
      wall(hit.range, &uh);
      hit.point = o + hit.range * d;
      hit.u = uh;
      hit.s = ArcLength(uh);
      // Outward normal of the wall: radial direction tilted by the radius slope d rho / ds.
      const Eigen::Vector3d radial = (hit.point - Position(uh)).normalized();
      const double drho_ds = (segments_[Locate(uh).first].rho1 - segments_[Locate(uh).first].rho0) /
                             Derivative(uh).norm();
      hit.normal = -(radial - drho_ds * Tangent(uh)).normalized();
      return hit;
    }
    if (next >= max_range) return std::nullopt;
    lam = next;
    u = un;
    f = fn;
  }
  return std::nullopt;
}

std::optional<RayHit> KnotChain::IntersectRayNear(const Eigen::Vector3d& o,
                                                  const Eigen::Vector3d& d, double max_range,
                                                  double u_origin, double range_guess,
                                                  double u_guess) const {
  if (segments_.empty() || !(range_guess > 0) || !std::isfinite(range_guess)) {
    return IntersectRay(o, d, max_range, u_origin);
  }
  auto wall = [&](double lambda, double* u) {
    const Eigen::Vector3d q = o + lambda * d;
    *u = ClosestParameterLocal(q, *u);
    return (q - Position(*u)).norm() - Radius(*u);
  };
  double u = u_guess;
  double l0 = range_guess, f0 = wall(l0, &u);
  double l1 = range_guess * 1.001 + 1e-4, u1 = u, f1 = wall(l1, &u1);
  bool ok = false;
  for (int it = 0; it < 12; ++it) {
    if (std::abs(f1) < 1e-12) {
      ok = true;
      break;
    }
    if (f1 == f0) break;
    const double l2 = l1 - f1 * (l1 - l0) / (f1 - f0);
    if (!(l2 > 0) || l2 > max_range || !std::isfinite(l2)) break;
    l0 = l1;
    f0 = f1;
    l1 = l2;
    f1 = wall(l1, &u1);
  }
  if (ok) {
    const Eigen::Vector3d q = o + l1 * d;
    const double along = (q - Position(u1)).dot(Tangent(u1));
    const bool beyond = (u1 <= front_id_ && along < -1e-9) || (u1 >= back_id() && along > 1e-9);
    double uh = u_origin, u9 = u1;
    if (!beyond && wall(0.5 * l1, &uh) < 0 && wall(0.9 * l1, &u9) < 0) {
      RayHit hit;
      hit.range = l1;
      hit.point = q;
      hit.u = u1;
      hit.s = ArcLength(u1);
      const auto [seg, f] = Locate(u1);
      const Eigen::Vector3d radial = (q - Position(u1)).normalized();
      const double drho_ds = (segments_[seg].rho1 - segments_[seg].rho0) / Derivative(u1).norm();
      hit.normal = -(radial - drho_ds * Tangent(u1)).normalized();
      return hit;
    }
  }
  return IntersectRay(o, d, max_range, u_origin);
}

TriangleMesh KnotChain::Mesh(double ring_spacing, int around) const {
  TriangleMesh mesh;
  if (segments_.empty() || ring_spacing <= 0 || around < 3) return mesh;
  const int rings = std::max(2, static_cast<int>(std::ceil(length() / ring_spacing)) + 1);
  for (int i = 0; i < rings; ++i) {
    const double s = s_front() + length() * i / (rings - 1);
    const double u = ParameterAtArcLength(s);
    const Eigen::Matrix3d A = FrameA(u);
    const Eigen::Vector3d c = Position(u);
    const double rho = Radius(u);
    for (int j = 0; j < around; ++j) {
      const double a = 2 * M_PI * j / around;
      mesh.vertices.push_back(
          (c + rho * (std::cos(a) * A.col(1) + std::sin(a) * A.col(2))).cast<float>());
    }
  }
  for (int i = 0; i + 1 < rings; ++i) {
    for (int j = 0; j < around; ++j) {
      const int a = i * around + j, b = i * around + (j + 1) % around;
      const int c = a + around, e = b + around;
      mesh.faces.emplace_back(a, b, c);
      mesh.faces.emplace_back(b, e, c);
    }
  }
  return mesh;
}

}  // namespace tunnelsam

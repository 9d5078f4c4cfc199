#include "core/map/tag_centreline.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <set>

namespace tunnelsam {

bool TagCentrelineConfig::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = std::string("tag_centreline: ") + m;
    return false;
  };
  if (!(min_pair_angle_deg >= 10 && min_pair_angle_deg <= 170)) {
    return fail("min_pair_angle_deg must be in [10, 170]");
  }
  if (!(max_pair_distance > 0 && max_line_gap > 0 && min_radius >= 0)) {
    return fail("max_pair_distance and max_line_gap > 0, min_radius >= 0");
  }
  if (!(knot_spacing >= 0.05 && knot_spacing <= 5)) return fail("knot_spacing in [0.05, 5] m");
  if (!(axial_window >= 0)) return fail("axial_window >= 0");
  return true;
}

bool IntersectLines(const std::vector<Eigen::Vector3d>& p, const std::vector<Eigen::Vector3d>& n,
                    Eigen::Vector3d* point, double* rms) {
  // Minimises sum |(I - n n^T)(x - p_i)|^2: the normal equations are eq. 8.1-8.3 (the sign
  // of S and C flipped together).
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  Eigen::Vector3d C = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < p.size(); ++i) {
    const Eigen::Vector3d u = n[i].normalized();
    const Eigen::Matrix3d M = u * u.transpose() - Eigen::Matrix3d::Identity();
    S += M;
    C += M * p[i];
  }
  // S is negative semidefinite; parallel lines leave one eigenvalue near zero.
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(-S);
  if (p.size() < 2 || es.eigenvalues()(0) < 1e-3 * static_cast<double>(p.size())) return false;
  *point = S.ldlt().solve(C);
  if (rms) {
    double e = 0;
    for (size_t i = 0; i < p.size(); ++i) {
      const Eigen::Vector3d u = n[i].normalized();
      const Eigen::Vector3d d = *point - p[i];
      e += (d - d.dot(u) * u).squaredNorm();
    }
    *rms = std::sqrt(e / static_cast<double>(p.size()));
  }
  return true;
}

Eigen::Vector3d BernsteinPoint(const std::vector<Eigen::Vector3d>& control, double t) {
  // de Casteljau: numerically stable at high degree, unlike the expanded Bernstein sum.
  std::vector<Eigen::Vector3d> b = control;
  for (size_t k = b.size(); k > 1; --k) {
    for (size_t i = 0; i + 1 < k; ++i) b[i] = (1 - t) * b[i] + t * b[i + 1];
  }
  return b.empty() ? Eigen::Vector3d::Zero() : b[0];
}

Eigen::Vector3d BernsteinDerivative(const std::vector<Eigen::Vector3d>& control, double t) {
  if (control.size() < 2) return Eigen::Vector3d::Zero();
  std::vector<Eigen::Vector3d> d(control.size() - 1);
  for (size_t i = 0; i + 1 < control.size(); ++i) d[i] = control[i + 1] - control[i];
  return static_cast<double>(d.size()) * BernsteinPoint(d, t);
}

double TagCentreline::RadiusAt(double s) const {
  const double len = std::max(chain.length(), 1e-9);
  const double t = std::clamp((s - chain.s_front()) / len, 0.0, 1.0);
  return radius_coefficients[0] * (1 - t) * (1 - t) + radius_coefficients[1] * 2 * t * (1 - t) +
         radius_coefficients[2] * t * t;
}

Status FitTagCentreline(const std::map<int, Pose>& tags, const TagCentrelineConfig& config,
                        TagCentreline* out) {
  if (std::string why; !config.IsValid(&why)) return Status::Error(why);
  *out = TagCentreline();
  std::vector<int> ids;
  std::vector<Eigen::Vector3d> pos, nor;
  for (const auto& [id, T] : tags) {
    if (!T.p.allFinite() || !T.q.coeffs().allFinite()) continue;
    ids.push_back(id);
    pos.push_back(T.p);
    nor.push_back(T.q.toRotationMatrix().col(2));
  }
  // Opposite pairs, each unordered pair once.
  const double cos_min = std::cos(config.min_pair_angle_deg * M_PI / 180);
  std::set<std::pair<int, int>> seen;
  std::vector<std::pair<Eigen::Vector3d, std::pair<int, int>>> points;
  std::vector<double> gaps;
  for (size_t i = 0; i < ids.size(); ++i) {
    int best = -1;
    double best_d = config.max_pair_distance;
    for (size_t j = 0; j < ids.size(); ++j) {
      if (j == i || nor[i].dot(nor[j]) > cos_min) continue;
      const double d = (pos[i] - pos[j]).norm();
      if (d < best_d) best_d = d, best = static_cast<int>(j);
    }
    if (best < 0) continue;
    const std::pair<int, int> key = std::minmax(ids[i], ids[best]);
    if (!seen.insert(key).second) continue;
    Eigen::Vector3d x;
    double gap = 0;
    if (!IntersectLines({pos[i], pos[best]}, {nor[i], nor[best]}, &x, &gap)) continue;
    // The gap between the lines is twice the RMS distance of the midpoint.
    if (2 * gap > config.max_line_gap) continue;
    // In front of both tags (their normals point into the tunnel) and off the wall.
    if ((x - pos[i]).dot(nor[i]) < config.min_radius ||
        (x - pos[best]).dot(nor[best]) < config.min_radius) {
      continue;
    }
    if (config.axial_window > 0) {
      // The tags around the pair along the axis: their normals cross the axis near x too.
      const Eigen::Vector3d axis = nor[i].cross(nor[best]).normalized();
      std::vector<Eigen::Vector3d> pw, nw;
      for (size_t k = 0; k < ids.size(); ++k) {
        const Eigen::Vector3d d = pos[k] - x;
        if (std::abs(d.dot(axis)) > config.axial_window || d.dot(nor[k]) > -config.min_radius) {
          continue;  // too far along the axis, or not facing x
        }
        pw.push_back(pos[k]);
        nw.push_back(nor[k]);
      }
      Eigen::Vector3d xw;
      if (pw.size() > 2 && IntersectLines(pw, nw, &xw)) x = xw;
    }
    points.push_back({x, key});
    gaps.push_back(2 * gap);
  }
  if (points.size() < 2) {
    return Status::Error("tag centreline: " + std::to_string(points.size()) +
                         " opposite tag pairs among " + std::to_string(ids.size()) +
                         " tags (need 2; tags on both sides of the tunnel)");
  }
  // Order along the principal direction of the points (the tunnel runs along it; a tunnel
  // that folds back on itself within one fit is not supported).
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& pt : points) mean += pt.first;
  mean /= static_cast<double>(points.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& pt : points) cov += (pt.first - mean) * (pt.first - mean).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  Eigen::Vector3d axis = es.eigenvectors().col(2);
  std::vector<size_t> order(points.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    return (points[a].first - mean).dot(axis) < (points[b].first - mean).dot(axis);
  });
  for (size_t i : order) {
    out->control_points.push_back(points[i].first);
    out->pairs.push_back(points[i].second);
    out->pair_gap.push_back(gaps[i]);
  }
  // Sample the curve densely, then knots at equal arc length.
  const int n = 2000;
  std::vector<double> cum(n + 1, 0.0);
  Eigen::Vector3d prev = BernsteinPoint(out->control_points, 0);
  for (int k = 1; k <= n; ++k) {
    const Eigen::Vector3d x = BernsteinPoint(out->control_points, double(k) / n);
    cum[k] = cum[k - 1] + (x - prev).norm();
    prev = x;
  }
  const double length = cum[n];
  if (length < 2 * config.knot_spacing) {
    return Status::Error("tag centreline: the curve through " +
                         std::to_string(out->control_points.size()) + " points is only " +
                         std::to_string(length) + " m long");
  }
  MapConfig mc;
  mc.chord = config.knot_spacing;
  out->chain = KnotChain(mc);
  const int knots = static_cast<int>(std::floor(length / config.knot_spacing)) + 1;
  int k = 0;
  for (int i = 0; i < knots; ++i) {
    const double target = i * length / (knots - 1);
    while (k < n && cum[k + 1] < target) ++k;
    const double f = cum[k + 1] > cum[k] ? (target - cum[k]) / (cum[k + 1] - cum[k]) : 0;
    const double t = std::clamp((k + f) / n, 0.0, 1.0);
    Knot kn;
    kn.r = BernsteinPoint(out->control_points, t);
    kn.t = BernsteinDerivative(out->control_points, t).normalized();
    kn.rho = 1;  // set from the radius fit below
    if (Status st = out->chain.PushBack(kn); !st.ok()) {
      return Status::Error("tag centreline: " + st.message());
    }
  }
  // Radii: each tag's distance from the curve; degree-2 Bernstein polynomial in s by least
  // squares (thesis Fig. 8.12).
  Eigen::MatrixXd A(static_cast<int>(ids.size()), 3);
  Eigen::VectorXd b(static_cast<int>(ids.size()));
  int rows = 0;
  for (size_t i = 0; i < ids.size(); ++i) {
    const SpinePoint sp = out->chain.ClosestPoint(pos[i]);
    const double s = sp.s;
    if (s <= out->chain.s_front() + 1e-6 || s >= out->chain.s_back() - 1e-6) continue;  // beyond
    out->tag_radii.push_back({ids[i], s, sp.distance});
    const double t = (s - out->chain.s_front()) / out->chain.length();
    A.row(rows) << (1 - t) * (1 - t), 2 * t * (1 - t), t * t;
    b(rows++) = sp.distance;
  }
  if (rows >= 3) {
    out->radius_coefficients = A.topRows(rows).colPivHouseholderQr().solve(b.head(rows));
  } else {
    double mean_r = 0;
    for (const auto& tr : out->tag_radii) mean_r += tr.radius;
    mean_r = out->tag_radii.empty() ? 1.0 : mean_r / out->tag_radii.size();
    out->radius_coefficients.setConstant(mean_r);
  }
  for (int id = out->chain.front_id(); id <= out->chain.back_id(); ++id) {
    Knot kn = out->chain.knot(id);
    kn.rho = std::max(0.05, out->RadiusAt(out->chain.ArcLength(static_cast<double>(id))));
    if (Status st = out->chain.SetKnot(id, kn); !st.ok()) {
      return Status::Error("tag centreline: " + st.message());
    }
  }
  return Status::Ok();
}

}  // namespace tunnelsam

#include "solvers/map_builder.h"

#include <algorithm>
#include <cmath>

#include "core/map/bezier_segment.h"

namespace tunnelsam {
namespace {

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b)) * 180 / M_PI;
}

}  // namespace

bool MapBuilderConfig::IsValid(std::string* why) const {
  if (!(max_tangent_jump_deg > 0 && max_radius_jump > 0 && max_end_offset > 0 && max_range > 0 &&
        max_new_knots_per_scan >= 1 && max_bridge >= 0)) {
    if (why) {
      *why = "map builder: limits must be > 0 (max_bridge >= 0), max_new_knots_per_scan >= 1";
    }
    return false;
  }
  return true;
}

Status ExtendMap(const KnotFitResult& fit, const Pose& T_W_L, const MapBuilderConfig& c,
                 KnotChain* map, MapUpdate* up) {
  std::string why;
  if (!c.IsValid(&why)) return Status::Error(why);
  *up = MapUpdate();
  if (fit.knots.size() < 2) {
    up->skipped = fit.knots.empty() ? "scan has no knots" : "scan has one knot";
    return Status::Ok();
  }
  // The scan's chain in W (the fitter spaces its knots by one chord, ordered along t).
  // Its spacing may differ from the map's (window.fit_chord): the map then takes knots
  // re-sampled from it at the map's chord. A fit that does not say is at the map's chord.
  MapConfig scan_config = map->config();
  const bool same_spacing = !(fit.chord > 0) || std::abs(fit.chord / map->chord() - 1) < 1e-9;
  if (!same_spacing) scan_config.chord = fit.chord;
  KnotChain scan_chain(scan_config);
  for (const FittedKnot& f : fit.knots) {
    Knot k;
    k.r = T_W_L * f.knot.r;
    k.t = (T_W_L.q * f.knot.t).normalized();
    k.rho = f.knot.rho;
    if (Status st = scan_chain.PushBack(k); !st.ok()) {
      up->skipped = "scan knots are no chain: " + st.message();
      return Status::Ok();
    }
  }
  // A knot of the scan chain at arc length s, its tangent the chain's chord over one map
  // chord around s (clamped to the chain), pointing along the scan chain's direction.
  auto sample = [&](double s) {
    const SpinePoint q = scan_chain.AtArcLength(s);
    const double h = 0.5 * map->chord();
    const Eigen::Vector3d ahead =
        scan_chain.AtArcLength(std::min(s + h, scan_chain.s_back())).position;
    const Eigen::Vector3d behind =
        scan_chain.AtArcLength(std::max(s - h, scan_chain.s_front())).position;
    Knot k;
    k.r = q.position;
    k.t = (ahead - behind).normalized();
    k.rho = q.radius;
    return k;
  };
  if (map->empty()) {  // the scan's knots within max_range of the sensor (contiguous)
    std::vector<Knot> knots(scan_chain.knots().begin(), scan_chain.knots().end());
    if (!same_spacing) {
      // Fitted at another spacing: the chain re-sampled at the map's chord, both ways from
      // its point closest to the sensor.
      const double s0 = scan_chain.ClosestPoint(T_W_L.p).s;
      std::vector<Knot> front;
      for (double s = s0 - map->chord(); s >= scan_chain.s_front() - 1e-9; s -= map->chord()) {
        front.push_back(sample(s));
      }
      knots.assign(front.rbegin(), front.rend());
      for (double s = s0; s <= scan_chain.s_back() + 1e-9; s += map->chord()) {
        knots.push_back(sample(s));
      }
    }
    for (const Knot& k : knots) {
      if ((k.r - T_W_L.p).norm() <= c.max_range) TS_RETURN_IF_ERROR(map->PushBack(k));
    }
    up->initialised = !map->empty();
    if (!up->initialised) up->skipped = "no scan knot within max_range";
    return Status::Ok();
  }
  // Orient the scan chain like the map (a scan may fit its chain pointing backwards).
  const SpinePoint mid =
      map->ClosestPoint(scan_chain.Position(scan_chain.front_id() + 0.5 * (scan_chain.size() - 1)));
  const bool flipped =
      mid.tangent.dot(scan_chain.Tangent(scan_chain.front_id() + 0.5 * (scan_chain.size() - 1))) <
      0;
  auto sample_as_map = [&](double s) {  // oriented like the map
    Knot k = sample(s);
    if (flipped) k.t = -k.t;
    return k;
  };
  auto extend = [&](bool at_back) {
    int added = 0;
    // Along the scan chain, the map's direction at this end (+1: increasing arc length).
    const double step = at_back != flipped ? 1 : -1;
    const double s_near = step > 0 ? scan_chain.s_front() : scan_chain.s_back();
    for (int n = 0; n < c.max_new_knots_per_scan; ++n) {
      const Knot& end = at_back ? map->knot(map->back_id()) : map->knot(map->front_id());
      const Eigen::Vector3d e = at_back ? end.t : Eigen::Vector3d(-end.t);  // extension direction
      const SpinePoint sp = scan_chain.ClosestPoint(end.r);
      Knot k;
      const bool bridging = sp.beyond_end && std::abs(sp.s - s_near) < 1e-6 && c.max_bridge > 0;
      if (bridging) {
        // The map ends short of where the scan's chain begins: a stretch no scan fitted (a
        // person or scaffolding at the wall, a lidar dropout) while the robot moved on.
        // Without a bridge the map would never grow again. The gap is bridged with the
        // map's own segment shape (a Bezier from the map's end to the chain's first knot)
        // when the chain's end tangent passes the map's end closely.
        const Knot b = sample_as_map(s_near);
        const Eigen::Vector3d be = at_back ? b.t : Eigen::Vector3d(-b.t);
        const Eigen::Vector3d d = b.r - end.r;
        const double gap = d.dot(e);
        const double lateral = (d - be * d.dot(be)).norm();
        // Along a bend the chain's end tangent misses the map's end by ~ gap x (the turn
        // across the gap) / 2 (a circular arc); a chain off by more is not this tube.
        const double turn = std::acos(std::clamp(e.dot(be), -1.0, 1.0));
        if (!(gap > 0 && gap <= c.max_bridge && lateral <= c.max_end_offset + 0.5 * gap * turn)) {
          break;
        }
        if (gap < map->chord()) {  // the new knot is on the scan's chain
          const double s_new = s_near + step * (map->chord() - gap);
          if (s_new < scan_chain.s_front() || s_new > scan_chain.s_back()) break;
          k = sample_as_map(s_new);
        } else {  // in the gap
          Eigen::Vector3d P[4];
          BezierControlPoints<double>(end.r, e, b.r, be, P);
          const double f = map->chord() / d.norm();
          k.r = BezierPoint(P, f);
          const Eigen::Vector3d dir = BezierDerivative(P, f).normalized();
          k.t = at_back ? dir : Eigen::Vector3d(-dir);
          k.rho = SegmentRadius(end.rho, b.rho, f);
        }
      } else {
        if (sp.beyond_end || sp.distance > c.max_end_offset) break;
        // One chord further along the map's direction, on the scan's chain.
        const double s_new = sp.s + step * map->chord();
        if (s_new < scan_chain.s_front() || s_new > scan_chain.s_back()) break;
        k = sample_as_map(s_new);
      }
      // A closer scan will add it; a bridged knot is the map's shape, not this scan's fit,
      // and after a lidar dropout longer than the range no closer scan ever comes.
      if (!bridging && (k.r - T_W_L.p).norm() > c.max_range) break;
      if (AngleDeg(k.t, end.t) > c.max_tangent_jump_deg ||
          std::abs(k.rho / end.rho - 1) > c.max_radius_jump) {
        break;
      }
      if (!(at_back ? map->PushBack(k) : map->PushFront(k)).ok()) break;
      ++added;
      if (bridging) ++up->bridged;
    }
    return added;
  };
  up->added_back = extend(true);
  up->added_front = extend(false);
  if (up->added_back + up->added_front == 0) up->skipped = "nothing beyond the map's ends";
  return Status::Ok();
}

}  // namespace tunnelsam

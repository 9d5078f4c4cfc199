// The map grown from per-scan knot fits at the true poses over a center-hill flight (level
// section, bend, incline, hover at the gate) matches the true map in position and radius,
// stops at the gate and keeps its own chord spacing, also from fits at twice its spacing
// (window.fit_chord: re-sampled); bad input is a skip, not a corruption.
#include "solvers/map_builder.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <tuple>

#include "datasets/lidar_simulator.h"
#include "tests/sim_flight.h"

namespace tunnelsam {
namespace {

void GrowMap(double fit_chords) {
  const auto f = test::MakeSimFlight("center-hill", 60);
  const KnotChain& truth = f->scene.spine();
  MapConfig mc = truth.config();
  mc.chord = 0.5;  // a 0.5 m map (the library default; the estimator's is 1 m); fits at 0.5 or 1 m
  KnotFitConfig kc;
  kc.chord = fit_chords * mc.chord;
  kc.slab /= fit_chords;  // the same point sets per knot (+-0.5 m)
  KnotChain map(mc);
  int scans = 0, extended = 0;
  double s_min = 1e9, s_max = -1e9;  // flown extent along the true spine
  for (double t = 1.0; t < 59.0; t += 1.0) {
    const LidarScan raw =
        SimulateLidarScan(f->scene, *f->traj, f->rig.lidar, LidarSimConfig(), t, 0, 1000 + scans);
    const ScanMotion m = test::TrueScanMotion(*f->traj, f->rig.lidar, t);
    ProcessedScan p;
    ASSERT_TRUE(PreprocessScan(raw, f->rig.lidar, LidarPreprocessConfig(), &m, &p).ok());
    KnotFitResult fit;
    ASSERT_TRUE(FitTunnelKnots(p, kc, nullptr, &fit).ok());
    const Pose T_W_L = f->traj->At(t).T_W_B * f->rig.lidar.T_lidar_imu.Inverse();
    MapUpdate up;
    ASSERT_TRUE(ExtendMap(fit, T_W_L, MapBuilderConfig(), &map, &up).ok());
    extended += up.added_back + up.added_front > 0;
    const double s = truth.ClosestPoint(T_W_L.p).s;
    s_min = std::min(s_min, s);
    s_max = std::max(s_max, s);
    ++scans;
  }
  ASSERT_GE(map.size(), 2u);
  std::vector<double> cen, tan, rad;
  size_t beyond = 0;
  for (const Knot& k : map.knots()) {
    const KnotError e = CompareKnot(k, truth);
    if (e.beyond_end) {
      ++beyond;
      continue;
    }
    cen.push_back(e.centre);
    tan.push_back(e.tangent_deg);
    rad.push_back(e.radius_rel);
  }
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
  };
  auto worst = [](const std::vector<double>& v) { return *std::max_element(v.begin(), v.end()); };
  const SpinePoint a = truth.ClosestPoint(map.knot(map.front_id()).r);
  const SpinePoint b = truth.ClosestPoint(map.knot(map.back_id()).r);
  std::printf(
      "%d scans (%d extended the map): %zu knots over s = %.1f .. %.1f m (flown %.1f .. %.1f, "
      "true map ends at %.1f); centre median %.2f cm worst %.2f cm, tangent median %.2f deg "
      "worst %.2f deg, radius median %.3f %% worst %.3f %%, %zu beyond the truth\n",
      scans, extended, map.size(), a.s, b.s, s_min, s_max, truth.s_back(), 100 * median(cen),
      100 * worst(cen), median(tan), worst(tan), 100 * median(rad), 100 * worst(rad), beyond);
  EXPECT_EQ(beyond, 0u);  // nothing past the gate
  EXPECT_LT(a.s, s_min);  // the map covers the flown extent (lidar sees ahead and behind)
  EXPECT_GT(b.s, s_max);
  EXPECT_LT(median(cen), 0.02);
  // Measured: tangent median 0.42 deg, but single knots off by up to 4.3 deg where the map
  // end lagged and the robot caught up with it: the new knots then come from next to the
  // sensor, where the scan sees only side walls (the chord tangent halved the worst case
  // from 6.4 deg). The smoother refines knots; this only seeds them.
  EXPECT_LT(median(tan), 1.0);
  EXPECT_LT(median(rad), 0.01);
  EXPECT_LT(worst(cen), 0.10);
  for (int id = map.front_id(); id < map.back_id(); ++id) {  // the map keeps its spacing
    EXPECT_NEAR((map.knot(id + 1).r - map.knot(id).r).norm(), map.chord(), 0.05 * map.chord());
  }
}

TEST(MapBuilder, GrowsTheTrueMapFromScans) { GrowMap(1); }

TEST(MapBuilder, GrowsTheTrueMapFromFitsAtTwiceItsSpacing) { GrowMap(2); }

// A 12 m radius bend in the x-z plane (the center-hill bend's radius), arc length s from the
// origin along +x.
constexpr double kBendRadius = 12;
Knot OnBend(double s) {
  Knot k;
  const double a = s / kBendRadius;
  k.r = Eigen::Vector3d(kBendRadius * std::sin(a), 0, kBendRadius * (1 - std::cos(a)));
  k.t = Eigen::Vector3d(std::cos(a), 0, std::sin(a));
  k.rho = 1.5;
  return k;
}
// A scan's fit over s0 .. s1 from a lidar at `sensor` (its axes those of W), reversed (index
// order and tangents) if `reversed`, shifted by `offset` in W.
KnotFitResult ScanChainOnBend(double s0, double s1, const Eigen::Vector3d& sensor, bool reversed,
                              const Eigen::Vector3d& offset = Eigen::Vector3d::Zero()) {
  KnotFitResult fit;
  fit.chord = 0.5;
  for (double s = s0; s <= s1 + 1e-9; s += fit.chord) {
    FittedKnot f;
    f.knot = OnBend(s);
    f.knot.r += offset - sensor;
    if (reversed) f.knot.t = -f.knot.t;
    fit.knots.push_back(f);
  }
  if (reversed) std::reverse(fit.knots.begin(), fit.knots.end());
  return fit;
}
KnotChain MapOnBend(double s0, double s1) {
  MapConfig mc;
  mc.chord = 0.5;
  KnotChain map(mc);
  for (double s = s0; s <= s1 + 1e-9; s += map.chord()) EXPECT_TRUE(map.PushBack(OnBend(s)).ok());
  return map;
}
// Largest distance of the map's knots from the bend, largest tangent error [deg].
std::pair<double, double> BendErrors(const KnotChain& map) {
  double dist = 0, tan = 0;
  const Eigen::Vector3d centre(0, 0, kBendRadius);
  for (const Knot& k : map.knots()) {
    const Eigen::Vector3d q = k.r - centre;
    dist = std::max({dist, std::abs(q.norm() - kBendRadius), std::abs(k.r.y())});
    const Eigen::Vector3d t_true = q.cross(Eigen::Vector3d::UnitY()).normalized();
    tan = std::max(tan, std::acos(std::min(1.0, k.t.dot(t_true))) * 180 / M_PI);
  }
  return {dist, tan};
}

// A scan whose chain begins a little beyond the map's end (a stretch no scan fitted, a
// dropout) extends the map across the gap along the bend; a gap beyond max_bridge, or a
// chain whose end tangent misses the map's end, adds nothing.
TEST(MapBuilder, BridgesAGapBeforeTheScansChain) {
  for (const bool reversed : {false, true}) {
    for (const double gap : {0.3, 1.3}) {
      SCOPED_TRACE(testing::Message() << "gap " << gap << " m, reversed chain " << reversed);
      // At the map's back: map over s = 0 .. 3 m, the scan's chain from 3 + gap.
      KnotChain map = MapOnBend(0, 3);
      const double s0 = 3 + gap, s1 = s0 + 5;
      Pose T_W_L;
      T_W_L.p = OnBend(s0 + 2.5).r;
      MapUpdate up;
      ASSERT_TRUE(ExtendMap(ScanChainOnBend(s0, s1, T_W_L.p, reversed), T_W_L, MapBuilderConfig(),
                            &map, &up)
                      .ok());
      EXPECT_GE(up.added_back, 4) << up.skipped;
      EXPECT_GE(up.bridged, 1);
      EXPECT_EQ(up.added_front, 0);
      EXPECT_GT(map.ClosestPoint(OnBend(s0 + 1).r).s, 3 + gap);  // the map reaches the chain
      auto [dist, tan] = BendErrors(map);
      EXPECT_LT(dist, 0.005);
      EXPECT_LT(tan, 0.5);
      for (int id = map.front_id(); id < map.back_id(); ++id) {
        EXPECT_NEAR((map.knot(id + 1).r - map.knot(id).r).norm(), map.chord(), 0.3 * map.chord());
      }
      // At the map's front: map over s = 6 .. 9 m, the scan's chain ending at 6 - gap.
      KnotChain front = MapOnBend(6, 9);
      T_W_L.p = OnBend(6 - gap - 2.5).r;
      ASSERT_TRUE(ExtendMap(ScanChainOnBend(1 - gap, 6 - gap, T_W_L.p, reversed), T_W_L,
                            MapBuilderConfig(), &front, &up)
                      .ok());
      EXPECT_GE(up.added_front, 4) << up.skipped;
      EXPECT_GE(up.bridged, 1);
      std::tie(dist, tan) = BendErrors(front);
      EXPECT_LT(dist, 0.005);
      EXPECT_LT(tan, 0.5);
    }
  }
  // Map over s = 0 .. 3 m, the scan's chain over s0 .. s0 + 5 m seen from s0 + 2.5 m.
  auto added = [](double s0, const MapBuilderConfig& c,
                  const Eigen::Vector3d& offset = Eigen::Vector3d::Zero()) {
    KnotChain map = MapOnBend(0, 3);
    Pose T_W_L;
    T_W_L.p = OnBend(s0 + 2.5).r;
    MapUpdate up;
    EXPECT_TRUE(
        ExtendMap(ScanChainOnBend(s0, s0 + 5, T_W_L.p, false, offset), T_W_L, c, &map, &up).ok());
    return up.added_back + up.added_front;
  };
  const MapBuilderConfig defaults;
  EXPECT_GT(added(3.3, defaults), 0);
  // After a lidar dropout: the chain begins 4 m beyond the map's end, the sensor 6.5 m beyond
  // it (beyond max_range 5 m, where a fitted knot would wait for a closer scan; none comes).
  // The bridge follows the bend less closely than a short one (measured 6.1 mm, 0.57 deg).
  {
    KnotChain map = MapOnBend(0, 3);
    Pose T_W_L;
    T_W_L.p = OnBend(9.5).r;
    MapUpdate up;
    ASSERT_TRUE(ExtendMap(ScanChainOnBend(7, 12, T_W_L.p, false), T_W_L, defaults, &map, &up).ok());
    EXPECT_GE(up.bridged, 3) << up.skipped;
    EXPECT_GT(map.ClosestPoint(OnBend(8).r).s, 7);  // the map reaches the chain
    auto [dist, tan] = BendErrors(map);
    EXPECT_LT(dist, 0.01);
    EXPECT_LT(tan, 1.0);
  }
  MapBuilderConfig short_bridge;
  short_bridge.max_bridge = 2;
  EXPECT_GT(added(4.9, short_bridge), 0);
  EXPECT_EQ(added(5.5, short_bridge), 0);  // 2.5 m > max_bridge
  // The chain's end tangent passes 0.3 m beside the map's end.
  EXPECT_EQ(added(3.3, defaults, Eigen::Vector3d(0, 0.3, 0)), 0);
  MapBuilderConfig no_bridge;
  no_bridge.max_bridge = 0;
  EXPECT_EQ(added(3.3, no_bridge), 0);
}

TEST(MapBuilder, BadInputIsASkip) {
  KnotChain map;
  KnotFitResult none;
  MapUpdate up;
  ASSERT_TRUE(ExtendMap(none, Pose(), MapBuilderConfig(), &map, &up).ok());
  EXPECT_TRUE(map.empty());
  EXPECT_FALSE(up.skipped.empty());
  KnotFitResult broken;  // two knots that are no chain (10 m apart)
  broken.knots.resize(2);
  broken.knots[1].knot.r = Eigen::Vector3d(10, 0, 0);
  ASSERT_TRUE(ExtendMap(broken, Pose(), MapBuilderConfig(), &map, &up).ok());
  EXPECT_TRUE(map.empty());
  EXPECT_NE(up.skipped.find("no chain"), std::string::npos) << up.skipped;
  MapBuilderConfig bad;
  bad.max_new_knots_per_scan = 0;
  EXPECT_FALSE(ExtendMap(none, Pose(), bad, &map, &up).ok());
}

}  // namespace
}  // namespace tunnelsam

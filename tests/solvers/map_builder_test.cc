// The map grown from per-scan knot fits at the true poses over a center-hill flight (level
// section, bend, incline, hover at the gate) matches the true map in position and radius,
// stops at the gate and keeps its own chord spacing, also from fits at twice its spacing
// (window.fit_chord: re-sampled); bad input is a skip, not a corruption.
#include "solvers/map_builder.h"

#include <gtest/gtest.h>

#include <algorithm>

#include "datasets/lidar_simulator.h"
#include "tests/sim_flight.h"

namespace tunnelsam {
namespace {

void GrowMap(double fit_chords) {
  const auto f = test::MakeSimFlight("center-hill", 60);
  const KnotChain& truth = f->scene.spine();
  MapConfig mc = truth.config();
  mc.chord = KnotFitConfig().chord;  // the estimator's map: the fitter's default spacing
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

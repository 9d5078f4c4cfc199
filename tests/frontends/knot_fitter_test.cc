// Per-scan knot fitting against the simulator's ground truth (the short version of the
// issue's acceptance on center-hill), the gate stop, obstacle labels, both fitters, bad
// input, planar scans as cylinder residuals, and PCL's real mug cloud.
#include "frontends/lidar/knot_fitter.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <map>
#include <random>

#include "core/geometry/so3.h"
#include "core/io/point_cloud.h"
#include "datasets/lidar_simulator.h"
#include "datasets/scene.h"
#include "datasets/simulator.h"
#include "factors/cylinder_point_factor.h"
#include "frontends/lidar/end_wall.h"
#include "tests/sim_flight.h"
#include "tests/test_util.h"

namespace tunnelsam {
namespace {

using Flight = test::SimFlight;
std::unique_ptr<Flight> MakeFlight(const std::string& preset, double duration, int seed = 1) {
  return test::MakeSimFlight(preset, duration, seed);
}

Pose LidarPose(const Flight& f, const LidarCalibration& calib, double t) {
  return f.traj->At(t).T_W_B * calib.T_lidar_imu.Inverse();
}

struct ScanFit {
  ProcessedScan scan;
  KnotFitResult fit;
  Pose T_W_L;
};

ScanFit FitAt(const Flight& f, double t, const KnotFitConfig& kc, uint64_t seed,
              double noise_scale = 1.0) {
  ScanFit out;
  LidarSimConfig lc;
  lc.noise_scale = noise_scale;
  if (noise_scale == 0) lc.drain_multipath = 0;
  const LidarScan raw = SimulateLidarScan(f.scene, *f.traj, f.rig.lidar, lc, t, 0, seed);
  const ScanMotion m = test::TrueScanMotion(*f.traj, f.rig.lidar, t);
  EXPECT_TRUE(PreprocessScan(raw, f.rig.lidar, LidarPreprocessConfig(), &m, &out.scan).ok());
  EXPECT_TRUE(FitTunnelKnots(out.scan, kc, nullptr, &out.fit).ok());
  out.T_W_L = LidarPose(f, f.rig.lidar, t);
  return out;
}

Knot ToWorld(const Pose& T, const Knot& k) {
  Knot w;
  w.r = T * k.r;
  w.t = T.q * k.t;
  w.rho = k.rho;
  return w;
}

double Median(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

TEST(KnotFitter, ExactStraightTubeIsRecovered) {
  const auto f = MakeFlight("straight", 20);
  // At cruise: during manoeuvres the constant-twist de-skew itself leaves up to ~2 cm at
  // 7 m behind the sensor (measured at t = 10 s), which is not the fitter's error.
  const double kCruise = 6.0;
  const ScanFit s = FitAt(*f, kCruise, KnotFitConfig(), 3, 0.0);
  ASSERT_TRUE(s.fit.failure.empty()) << s.fit.failure;
  ASSERT_GE(s.fit.knots.size(), 10u);
  std::printf("stops: %s / %s\n", s.fit.stop_forward.c_str(), s.fit.stop_backward.c_str());
  const KnotChain& truth = f->scene.spine();
  std::vector<double> cen, tan;
  for (const FittedKnot& k : s.fit.knots) {
    const KnotError e = CompareKnot(ToWorld(s.T_W_L, k.knot), truth);
    if (e.beyond_end) continue;  // past the tube's open end: nothing to compare with
    cen.push_back(e.centre);
    tan.push_back(e.tangent_deg);
    if (e.tangent_deg > 0.5 || e.centre > 0.005) {
      std::printf("  knot %d: %d points, centre %.4f m, tangent %.2f deg, sigma_t %.2f deg\n",
                  k.index, k.num_points, e.centre, e.tangent_deg,
                  std::sqrt(k.covariance(3, 3)) * 180 / M_PI);
    }
    EXPECT_LT(e.radius_rel, 0.002) << "knot " << k.index;
    // Covariance: symmetric positive definite.
    EXPECT_LT((k.covariance - k.covariance.transpose()).norm(), 1e-9);
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> es(k.covariance);
    EXPECT_GT(es.eigenvalues().minCoeff(), 0) << "knot " << k.index;
  }
  // PCA normals of kNN patches on a curved wall sampled along oblique rings tilt slightly
  // towards the axis, most for the sparse, grazing far slabs (measured: median 0.2 deg,
  // 0.68 deg / 7 mm at 7.5 m behind). Radial residuals alone remove it (below); with
  // realistic noise the normals still help (fit-scans: 0.32 vs 0.37 deg median).
  std::printf("exact data: centre median %.4f m max %.4f m, tangent median %.3f max %.3f deg\n",
              Median(cen), *std::max_element(cen.begin(), cen.end()), Median(tan),
              *std::max_element(tan.begin(), tan.end()));
  EXPECT_LT(Median(cen), 0.002);
  EXPECT_LT(Median(tan), 0.3);
  EXPECT_LT(*std::max_element(cen.begin(), cen.end()), 0.01);
  EXPECT_LT(*std::max_element(tan.begin(), tan.end()), 1.0);
  // Extensions are exactly one chord apart and ordered along t.
  for (size_t i = 1; i < s.fit.knots.size(); ++i) {
    const Knot& a = s.fit.knots[i - 1].knot;
    const Knot& b = s.fit.knots[i].knot;
    EXPECT_NEAR((b.r - a.r).norm(), KnotFitConfig().chord, 1e-9);
    EXPECT_GT((b.r - a.r).dot(a.t), 0);
    EXPECT_EQ(s.fit.knots[i].index, s.fit.knots[i - 1].index + 1);
  }
  // The root knot is the spine point closest to the sensor (r0 . t0 = 0).
  const FittedKnot& root = s.fit.knots[s.fit.root()];
  EXPECT_NEAR(root.knot.r.dot(root.knot.t), 0, 1e-9);
  // Radial residuals only (normals and the Watson prior switched off): the bias goes.
  KnotFitConfig radial;
  radial.normal_sigma_floor = 100;
  radial.watson_gamma = 0;
  const ScanFit r = FitAt(*f, kCruise, radial, 3, 0.0);
  ASSERT_GE(r.fit.knots.size(), 10u);
  for (const FittedKnot& k : r.fit.knots) {
    const KnotError e = CompareKnot(ToWorld(r.T_W_L, k.knot), truth);
    if (e.beyond_end) continue;
    EXPECT_LT(e.tangent_deg, 0.2) << "radial only, knot " << k.index;
    // (centres: up to 7 mm at 8 m behind, from the constant-twist de-skew, not the fit)
    EXPECT_LT(e.centre, 0.01) << "radial only, knot " << k.index;
  }
}

// The acceptance on center-hill with realistic noise, on scans spread over a 60 s
// flight (level section, people, bend, incline, gate hover, return).
TEST(KnotFitter, CenterHillAccuracyBothFitters) {
  const auto f = MakeFlight("center-hill", 60);
  const KnotChain& truth = f->scene.spine();
  for (const std::string method : {"knots", "segments"}) {
    KnotFitConfig kc;
    kc.method = method;
    std::vector<double> rad, tan, cen;
    size_t beyond = 0;
    for (int i = 0; i < 12; ++i) {
      const double t = 4.0 + 4.5 * i;
      const ScanFit s = FitAt(*f, t, kc, 100 + i);
      EXPECT_TRUE(s.fit.failure.empty()) << method << " t " << t << ": " << s.fit.failure;
      for (const FittedKnot& k : s.fit.knots) {
        const KnotError e = CompareKnot(ToWorld(s.T_W_L, k.knot), truth);
        if (e.beyond_end) {
          ++beyond;
          continue;
        }
        rad.push_back(100 * e.radius_rel);
        tan.push_back(e.tangent_deg);
        cen.push_back(100 * e.centre);
      }
    }
    std::printf(
        "%-8s %zu knots: median radius %.3f %%, tangent %.3f deg, centre %.3f cm; %zu "
        "beyond the gate\n",
        method.c_str(), rad.size(), Median(rad), Median(tan), Median(cen), beyond);
    // 12 scans of ~8 m either side: more than 150 knots at 0.5 m spacing (75 / chord).
    EXPECT_GT(rad.size(), static_cast<size_t>(75 / kc.chord));
    if (method == "knots") {  // the thresholds apply to the default fitter
      EXPECT_LE(Median(rad), 1.0);
      EXPECT_LE(Median(tan), 0.5);
      EXPECT_LE(Median(cen), 2.0);
      EXPECT_EQ(beyond, 0u);
    }
  }
}

// The extension knots' prediction prior (knots.prediction_sigma_*, off by default): on the
// center-hill scans of the accuracy test it makes the fits more accurate (measured: median
// radius 0.105 -> 0.081 %, tangent 0.340 -> 0.313 deg), and a knot's covariance stays that of
// its own slab: even a prior far stronger than the data (0.05 deg) leaves it as it was.
TEST(KnotFitter, PredictionPriorSharpensFitsAndStaysOutOfTheCovariance) {
  const auto f = MakeFlight("center-hill", 60);
  const KnotChain& truth = f->scene.spine();
  struct Errors {
    std::vector<double> rad, tan;
    std::map<std::pair<int, int>, double> tangent_var;  // (scan, knot index) -> trace
  };
  auto run = [&](double sigma_deg, double sigma_radius) {
    KnotFitConfig kc;
    kc.prediction_sigma_deg = sigma_deg;
    kc.prediction_sigma_radius = sigma_radius;
    Errors e;
    for (int i = 0; i < 12; ++i) {
      const ScanFit s = FitAt(*f, 4.0 + 4.5 * i, kc, 100 + i);
      for (const FittedKnot& k : s.fit.knots) {
        const KnotError ke = CompareKnot(ToWorld(s.T_W_L, k.knot), truth);
        if (ke.beyond_end) continue;
        e.rad.push_back(100 * ke.radius_rel);
        e.tan.push_back(ke.tangent_deg);
        if (k.index != 0) e.tangent_var[{i, k.index}] = k.covariance.block<2, 2>(3, 3).trace();
      }
    }
    return e;
  };
  const Errors off = run(0, 0), on = run(1, 0.01), stiff = run(0.05, 0.01);
  std::printf("prediction prior off / on: median radius %.3f / %.3f %%, tangent %.3f / %.3f deg\n",
              Median(off.rad), Median(on.rad), Median(off.tan), Median(on.tan));
  EXPECT_LT(Median(on.rad), Median(off.rad));
  EXPECT_LT(Median(on.tan), Median(off.tan));
  std::vector<double> ratio;
  for (const auto& [key, v] : stiff.tangent_var) {
    if (auto it = off.tangent_var.find(key); it != off.tangent_var.end()) {
      ratio.push_back(v / it->second);
    }
  }
  ASSERT_GT(ratio.size(), 100u);
  // The 0.05 deg prior alone has a tangent variance ~1e-6 rad^2, far below the slabs'.
  std::printf("tangent variance with a 0.05 deg prior / without: median %.3f\n", Median(ratio));
  EXPECT_GT(Median(ratio), 0.5);
  EXPECT_LT(Median(ratio), 2.0);
}

// Hovering in front of the gate: the chain must end before it, with sane tangents, while
// the chapter-6 fitter (no stop rule but "too few points") runs into it.
TEST(KnotFitter, ChainStopsAtTheGate) {
  const auto f = MakeFlight("center-hill", 60);
  const KnotChain& truth = f->scene.spine();
  // Closest approach to the gate.
  double t_gate = 0, best = 1e9;
  for (double t = 0; t < 60; t += 0.25) {
    const double d = truth.s_back() - truth.ClosestPoint(f->traj->At(t).T_W_B.p).s;
    if (d < best) best = d, t_gate = t;
  }
  std::printf("closest approach to the gate: %.2f m at t = %.2f s\n", best, t_gate);
  ASSERT_LT(best, 4.0);
  double worst_knots = 0, worst_segments = 0;
  for (const std::string method : {"knots", "segments"}) {
    KnotFitConfig kc;
    kc.method = method;
    const ScanFit s = FitAt(*f, t_gate, kc, 7);
    ASSERT_FALSE(s.fit.knots.empty());
    double worst = 0;
    size_t beyond = 0;
    for (const FittedKnot& k : s.fit.knots) {
      const KnotError e = CompareKnot(ToWorld(s.T_W_L, k.knot), truth);
      beyond += e.beyond_end;
      worst = std::max(worst, e.tangent_deg);
    }
    std::printf("%-8s at the gate: %zu knots, worst tangent %.2f deg, %zu beyond, stop: %s\n",
                method.c_str(), s.fit.knots.size(), worst, beyond, s.fit.stop_forward.c_str());
    if (method == "knots") {
      EXPECT_EQ(beyond, 0u);
      EXPECT_LT(worst, 5.0);
      // the gate's points are not wall: unmapped or obstacle
      EXPECT_GT(s.fit.CountLabel(PointLabel::kUnmapped) + s.fit.CountLabel(PointLabel::kObstacle),
                50u);
      worst_knots = worst;
    } else {
      worst_segments = worst;
    }
  }
  EXPECT_LT(worst_knots, worst_segments);
}

// The gate as an end wall (frontends/lidar/end_wall.h): on the approach and the hover the
// plane beyond the chain end is the true gate (median normal error under 1 deg, the inliers'
// centroid within 1 cm of it, on noisy scans); in the level section, 20 m and more from it
// (standing people beyond the chain's end), no wall is found.
TEST(EndWall, GateIsFoundAndNothingElse) {
  const auto f = MakeFlight("center-hill", 60);
  const KnotChain& truth = f->scene.spine();
  const Knot& end = truth.knots().back();
  int found = 0, tried = 0, false_walls = 0, far_scans = 0;
  double worst_angle = 0, worst_offset = 0;
  std::vector<double> angles;
  for (double t = 2; t < 58; t += 0.5) {
    const double to_gate = truth.s_back() - truth.ClosestPoint(f->traj->At(t).T_W_B.p).s;
    const bool near = to_gate<4.5, far = to_gate> 20.0;
    if (!near && !far) continue;
    const ScanFit s = FitAt(*f, t, KnotFitConfig(), 11 + static_cast<uint64_t>(4 * t));
    if (s.fit.knots.empty()) continue;
    std::vector<EndWall> walls;
    ASSERT_TRUE(DetectEndWalls(s.scan, s.fit, EndWallConfig(), &walls).ok());
    if (far) {
      ++far_scans;
      false_walls += static_cast<int>(walls.size());
      continue;
    }
    ++tried;
    for (const EndWall& w : walls) {
      const Eigen::Vector3d n_W = s.T_W_L.q * w.n;
      const double d_W = w.d + n_W.dot(s.T_W_L.p);
      const double angle = std::acos(std::min(1.0, n_W.dot(-end.t))) * 180 / M_PI;
      // At the inliers' centroid (the plane's tilt is noisier: ~0.8 deg from 3 cm range noise
      // over a fan 0.5 m high).
      const double offset = std::abs(end.t.dot(s.T_W_L * w.centroid - end.r));
      angles.push_back(angle);
      (void)d_W;
      worst_angle = std::max(worst_angle, angle);
      worst_offset = std::max(worst_offset, offset);
      ++found;
      EXPECT_GE(w.inliers.size(), 30u);
      EXPECT_LT(w.rms, 0.05);  // range noise ~3 cm
    }
  }
  std::printf(
      "gate within 4.5 m: %d of %d scans found it, median %.2f deg, worst %.2f deg / %.1f mm; "
      "%d walls in %d far scans\n",
      found, tried, Median(angles), worst_angle, 1e3 * worst_offset, false_walls, far_scans);
  ASSERT_GE(tried, 10);
  EXPECT_GE(found, tried * 9 / 10);
  EXPECT_LT(Median(angles), 1.0);
  EXPECT_LT(worst_angle, 4.0);
  EXPECT_LT(worst_offset, 0.01);
  ASSERT_GE(far_scans, 20);
  EXPECT_EQ(false_walls, 0);
}

// Seed 8 of the 60 s flight has a person and a scaffold at about the same arc length on
// opposite walls: seen down the tube their fronts make a flat band across it, 1.3-1.5 m wide,
// with aligned normals, beyond the chain's end (where the clutter stops the knot fit). The
// odometry took it for a wall (3 m off the gate distance). The tube continues behind it
// (22-275 feature points more than 0.3 m beyond the plane; the gate: at most 7): no wall.
TEST(EndWall, ClutterTheTubeContinuesBehindIsNoWall) {
  const auto f = MakeFlight("center-hill", 60, 8);
  const KnotChain& truth = f->scene.spine();
  int scans = 0;
  auto walls_found = [&](const EndWallConfig& c) {
    int n = 0;
    scans = 0;
    for (double t = 8.5; t < 15.0; t += 0.3) {
      const double to_gate = truth.s_back() - truth.ClosestPoint(f->traj->At(t).T_W_B.p).s;
      EXPECT_GT(to_gate, 20.0);
      const ScanFit s = FitAt(*f, t, KnotFitConfig(), 11 + static_cast<uint64_t>(4 * t));
      if (s.fit.knots.empty()) continue;
      std::vector<EndWall> walls;
      EXPECT_TRUE(DetectEndWalls(s.scan, s.fit, c, &walls).ok());
      ++scans;
      n += static_cast<int>(walls.size());
    }
    return n;
  };
  EndWallConfig off;  // without the see-through check: walls in some of these scans
  off.max_see_through = 1e9;
  const int without = walls_found(off);
  const int with = walls_found(EndWallConfig());
  std::printf("%d scans: %d walls (%d without the see-through check)\n", scans, with, without);
  ASSERT_GE(scans, 15);
  EXPECT_GT(without, 0);
  EXPECT_EQ(with, 0);
}

// People and scaffolding (more than 15 cm off the true wall) are labelled obstacles; wall
// points are not.
TEST(KnotFitter, ObstaclesAreFlagged) {
  const auto f = MakeFlight("center-hill", 60);
  const KnotChain& truth = f->scene.spine();
  size_t obst = 0, obst_flagged = 0, wall = 0, wall_flagged = 0;
  for (double t = 3.0; t < 20.0; t += 1.5) {
    const ScanFit s = FitAt(*f, t, KnotFitConfig(), 11);
    for (size_t i = 0; i < s.scan.points.size(); ++i) {
      if (s.fit.labels[i] == PointLabel::kUnmapped) continue;
      const SpinePoint sp = truth.ClosestPoint(s.T_W_L * s.scan.points[i].p.cast<double>());
      if (sp.beyond_end) continue;
      const double off = std::abs(sp.distance - sp.radius);
      const bool flagged = s.fit.labels[i] == PointLabel::kObstacle;
      if (off > 0.15) {
        ++obst;
        obst_flagged += flagged;
      } else if (off < 0.05) {
        ++wall;
        wall_flagged += flagged;
      }
    }
  }
  std::printf("obstacles: %zu of %zu flagged; wall: %zu of %zu flagged\n", obst_flagged, obst,
              wall_flagged, wall);
  ASSERT_GT(obst, 100u);  // the flight passes people and scaffolding
  EXPECT_GE(double(obst_flagged) / obst, 0.95);
  EXPECT_LE(double(wall_flagged) / wall, 0.01);
}

TEST(KnotFitter, BadInputGivesAReasonNotACrash) {
  ProcessedScan empty;
  KnotFitResult r;
  ASSERT_TRUE(FitTunnelKnots(empty, KnotFitConfig(), nullptr, &r).ok());
  EXPECT_TRUE(r.knots.empty());
  EXPECT_FALSE(r.failure.empty());
  // A flat floor (all normals parallel) is no tunnel.
  ProcessedScan plane;
  for (int i = 0; i < 400; ++i) {
    ProcessedPoint p;
    p.p = Eigen::Vector3f(0.1f * (i % 20) - 1, 0.1f * (i / 20) - 1, -1);
    p.n = Eigen::Vector3f::UnitZ();
    p.cov = Eigen::Matrix3f::Identity() * 1e-4f;
    p.normal_sigma = 0.01f;
    plane.points.push_back(p);
  }
  ASSERT_TRUE(FitTunnelKnots(plane, KnotFitConfig(), nullptr, &r).ok());
  EXPECT_TRUE(r.knots.empty());
  EXPECT_NE(r.failure.find("no tunnel"), std::string::npos) << r.failure;
  EXPECT_EQ(r.labels.size(), plane.points.size());
  // NaN normals and points are survived (no knots from garbage, no crash).
  ProcessedScan junk = plane;
  for (size_t i = 0; i < junk.points.size(); i += 3) junk.points[i].n.setConstant(NAN);
  for (size_t i = 1; i < junk.points.size(); i += 3) junk.points[i].p.setConstant(NAN);
  EXPECT_TRUE(FitTunnelKnots(junk, KnotFitConfig(), nullptr, &r).ok());
  EXPECT_EQ(r.labels.size(), junk.points.size());
  KnotFitConfig bad;
  bad.method = "ransac";
  EXPECT_FALSE(FitTunnelKnots(plane, bad, nullptr, &r).ok());
  bad = KnotFitConfig();
  bad.chord = 0;
  EXPECT_FALSE(FitTunnelKnots(plane, bad, nullptr, &r).ok());
}

// Planar (2D) scanners give no normals (no knots) but their points are cylinder residuals:
// at the true pose and map they are within the range noise of the surface.
TEST(KnotFitter, PlanarScansMakeCylinderResiduals) {
  const auto f = MakeFlight("center-hill", 60);
  ASSERT_FALSE(f->rig.planar_lidars.empty());
  const KnotChain& truth = f->scene.spine();
  for (const LidarCalibration& calib : f->rig.planar_lidars) {
    LidarSimConfig lc;
    lc.azimuth_step_deg = 0.25;
    lc.drain_multipath = 0;  // long reflected returns are real outliers; not this test's topic
    const double t = 9.0;
    const LidarScan raw = SimulateLidarScan(f->scene, *f->traj, calib, lc, t, 0, 5);
    ProcessedScan scan;
    ASSERT_TRUE(PreprocessScan(raw, calib, LidarPreprocessConfig(), nullptr, &scan).ok());
    ASSERT_GT(scan.points.size(), 50u) << calib.name;
    EXPECT_FALSE(scan.points.front().has_normal);
    KnotFitResult r;
    ASSERT_TRUE(FitTunnelKnots(scan, KnotFitConfig(), nullptr, &r).ok());
    EXPECT_TRUE(r.knots.empty());
    EXPECT_NE(r.failure.find("planar"), std::string::npos);
    const Pose T_W_B = f->traj->At(t).T_W_B;
    const Pose T_B_L = calib.T_lidar_imu.Inverse();
    double pose[7] = {T_W_B.p.x(), T_W_B.p.y(), T_W_B.p.z(), T_W_B.q.x(),
                      T_W_B.q.y(), T_W_B.q.z(), T_W_B.q.w()};
    std::vector<double> res;
    for (const ProcessedPoint& p : scan.points) {
      const SpinePoint sp = truth.ClosestPoint(T_W_B * (T_B_L * p.p.cast<double>()));
      if (sp.beyond_end || sp.u >= truth.back_id()) continue;
      const int a = static_cast<int>(std::floor(sp.u));
      const Knot& ka = truth.knot(a);
      const Knot& kb = truth.knot(a + 1);
      double A[7] = {ka.r.x(), ka.r.y(), ka.r.z(), ka.t.x(), ka.t.y(), ka.t.z(), ka.rho};
      double B[7] = {kb.r.x(), kb.r.y(), kb.r.z(), kb.t.x(), kb.t.y(), kb.t.z(), kb.rho};
      const CylinderPointResidual factor(p.p.cast<double>(), T_B_L, calib.range_noise_sigma);
      double r = 0;
      ASSERT_TRUE(factor(pose, A, B, &r));
      res.push_back(std::abs(r));
    }
    std::sort(res.begin(), res.end());
    std::printf("%s: %zu points, |residual| median %.2f sigma, p90 %.2f sigma\n",
                calib.name.c_str(), res.size(), res[res.size() / 2], res[res.size() * 9 / 10]);
    EXPECT_LT(res[res.size() / 2], 1.0);  // |N(0,1)| median 0.67 (obstacles in the tail)
  }
}

}  // namespace
}  // namespace tunnelsam

#include <ceres/autodiff_cost_function.h>

#include "frontends/lidar/slab_cost.h"

namespace tunnelsam {
namespace {

// The analytic slab cost equals the autodiff functor, residuals and Jacobians, for both
// position parametrisations, including points far out in the Cauchy tail.
template <class Position>
void CompareSlabCosts(const Position& pos, std::vector<double> a) {
  std::mt19937 rng(3);
  std::normal_distribution<double> g(0, 1);
  std::vector<knot_fit::SlabPoint> pts;
  std::vector<int> idx;
  for (int i = 0; i < 40; ++i) {
    knot_fit::SlabPoint s;
    const double ang = 0.4 * i;
    s.p = Eigen::Vector3d(0.3 * g(rng), 1.5 * std::cos(ang), 1.5 * std::sin(ang)) +
          0.05 * Eigen::Vector3d(g(rng), g(rng), g(rng)) * (i % 7 == 0 ? 10 : 1);
    s.n = -Eigen::Vector3d(0.1 * g(rng), std::cos(ang), std::sin(ang)).normalized();
    s.w = 0.5 + 0.5 * (i % 3);
    s.sigma_r = 0.03;
    s.sigma_n = 0.05;
    pts.push_back(s);
    idx.push_back(i);
  }
  const int n = static_cast<int>(2 * idx.size());
  ceres::AutoDiffCostFunction<knot_fit::SlabCost<Position>, ceres::DYNAMIC, Position::kDim, 3, 1>
      autodiff(new knot_fit::SlabCost<Position>{&pts, &idx, 2.5, pos}, n);
  const knot_fit::SlabCostAnalytic<Position> analytic(&pts, &idx, 2.5, pos);
  double t[3] = {1.1, 0.05, -0.08}, rho[1] = {1.45};
  const double* params[3] = {a.data(), t, rho};
  std::vector<double> r1(n), r2(n), j1a(n * Position::kDim), j2a(n * Position::kDim), j1t(n * 3),
      j2t(n * 3), j1r(n), j2r(n);
  double* jac1[3] = {j1a.data(), j1t.data(), j1r.data()};
  double* jac2[3] = {j2a.data(), j2t.data(), j2r.data()};
  ASSERT_TRUE(autodiff.Evaluate(params, r1.data(), jac1));
  ASSERT_TRUE(analytic.Evaluate(params, r2.data(), jac2));
  auto max_diff = [](const std::vector<double>& x, const std::vector<double>& y) {
    double m = 0;
    for (size_t i = 0; i < x.size(); ++i) m = std::max(m, std::abs(x[i] - y[i]));
    return m;
  };
  EXPECT_LT(max_diff(r1, r2), 1e-12);
  EXPECT_LT(max_diff(j1a, j2a), 1e-9);
  EXPECT_LT(max_diff(j1t, j2t), 1e-9);
  EXPECT_LT(max_diff(j1r, j2r), 1e-9);
}

TEST(SlabCost, AnalyticJacobiansMatchAutodiff) {
  CompareSlabCosts(knot_fit::RootPosition{Eigen::Vector3d::UnitY(), 0.2}, {0.03, -0.02});
  CompareSlabCosts(knot_fit::ChordPosition{Eigen::Vector3d(-0.5, 0.01, 0.02), 0.5},
                   {0.98, 0.02, 0.03});
}

}  // namespace
}  // namespace tunnelsam

namespace tunnelsam {
namespace {

// Garbage in: random, degenerate and extreme clouds through the preprocessor and both
// fitters never crash, and whatever comes out is finite.
TEST(KnotFitter, RandomAndDegenerateCloudsNeverCrash) {
  std::mt19937 rng(17);
  std::uniform_real_distribution<float> u(-1, 1);
  LidarCalibration calib;
  for (int trial = 0; trial < 60; ++trial) {
    LidarScan scan;
    const int n = (trial % 6) * 400;
    const int kind = trial % 5;
    for (int i = 0; i < n; ++i) {
      LidarPoint p;
      switch (kind) {
        case 0:
          p.p = Eigen::Vector3f(u(rng), u(rng), u(rng)) * 6;
          break;  // blob
        case 1:
          p.p = Eigen::Vector3f(1, 2, 0.5f);
          break;  // one point
        case 2:
          p.p = Eigen::Vector3f(0.01f * i, 1, 0);
          break;  // a line
        case 3:
          p.p = Eigen::Vector3f(u(rng) * 5, u(rng) * 5, -1);
          break;  // a floor
        default:
          p.p = Eigen::Vector3f(u(rng), u(rng), u(rng)) * (i % 2 ? 1e-3f : 1e6f);
      }
      p.t = 0.1f * i / std::max(1, n);
      scan.points.push_back(p);
    }
    ProcessedScan ps;
    ScanMotion m;
    m.v_L = Eigen::Vector3d(u(rng), u(rng), u(rng)) * 3;
    for (const char* nm : {"grid", "knn"}) {
      LidarPreprocessConfig pc;
      pc.normal_method = nm;
      ASSERT_TRUE(PreprocessScan(scan, calib, pc, &m, &ps).ok());
      for (const char* method : {"knots", "segments"}) {
        KnotFitConfig kc;
        kc.method = method;
        KnotFitResult r;
        ASSERT_TRUE(FitTunnelKnots(ps, kc, nullptr, &r).ok());
        EXPECT_EQ(r.labels.size(), ps.points.size());
        for (const FittedKnot& k : r.knots) {
          EXPECT_TRUE(k.knot.r.allFinite() && k.knot.t.allFinite() && std::isfinite(k.knot.rho))
              << "trial " << trial << " " << nm << " " << method;
          EXPECT_TRUE(k.covariance.allFinite());
        }
      }
    }
  }
}

}  // namespace
}  // namespace tunnelsam

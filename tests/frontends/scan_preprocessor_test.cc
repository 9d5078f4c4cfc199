#include "frontends/lidar/scan_preprocessor.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <random>

#include "core/geometry/so3.h"
#include "datasets/lidar_simulator.h"
#include "datasets/scene.h"
#include "datasets/simulator.h"
#include "tests/sim_flight.h"

namespace tunnelsam {
namespace {

struct SimSetup {
  Scene scene;
  std::unique_ptr<Trajectory> traj;
  Rig rig;
};

SimSetup Make() {
  SimSetup s;
  SceneConfig sc;
  EXPECT_TRUE(SceneConfig::FromPreset("straight", &sc).ok());
  EXPECT_TRUE(Scene::Build(sc, 1, &s.scene).ok());
  FlightSummary sum;
  EXPECT_TRUE(PlanFlight(s.scene.spine(), 20, FlightConfig(), 1, &s.traj, &sum).ok());
  EXPECT_TRUE(LoadRig(BuiltinRigDir("penstock-quad"), &s.rig).ok());
  return s;
}

// Distance of a point given in the lidar frame at scan start to the (straight) wall.
double WallDistance(const SimSetup& s, double t, const Eigen::Vector3f& p) {
  const Pose T_W_L = s.traj->At(t).T_W_B * s.rig.lidar.T_lidar_imu.Inverse();
  const SpinePoint c = s.scene.spine().ClosestPoint(T_W_L * p.cast<double>());
  return std::abs(c.distance - c.radius);
}

TEST(ScanPreprocessor, DeskewedExactPointsLieOnTheWallWithRadialNormals) {
  const SimSetup s = Make();
  LidarSimConfig lc;
  lc.noise_scale = 0;
  const double t = 6.4;  // cruising at ~3 m/s: 30 cm of motion during the sweep
  const LidarScan scan = SimulateLidarScan(s.scene, *s.traj, s.rig.lidar, lc, t, 0, 1);
  LidarPreprocessConfig cfg;
  cfg.normal_method = "knn";  // the normal-quality bounds below are kNN's; grid: below
  ProcessedScan raw, fixed;
  ASSERT_TRUE(PreprocessScan(scan, s.rig.lidar, cfg, nullptr, &raw).ok());
  const ScanMotion m = test::TrueScanMotion(*s.traj, s.rig.lidar, t);
  EXPECT_GT(m.v_L.norm(), 1.0);
  ASSERT_TRUE(PreprocessScan(scan, s.rig.lidar, cfg, &m, &fixed).ok());
  ASSERT_GT(fixed.points.size(), 2000u);
  EXPECT_LT(fixed.stats.after_voxel, fixed.stats.input);
  double worst_raw = 0, worst = 0;
  std::vector<double> angles, dists;
  const Pose T_W_L = s.traj->At(t).T_W_B * s.rig.lidar.T_lidar_imu.Inverse();
  for (size_t i = 0; i < fixed.points.size(); ++i) {
    dists.push_back(WallDistance(s, t, fixed.points[i].p));
    worst = std::max(worst, dists.back());
    const Eigen::Vector3d q = T_W_L * fixed.points[i].p.cast<double>();
    const SpinePoint c = s.scene.spine().ClosestPoint(q);
    const Eigen::Vector3d inward = (c.position - q).normalized();
    const Eigen::Vector3d n = T_W_L.q * fixed.points[i].n.cast<double>();
    angles.push_back(std::acos(std::min(1.0, std::abs(n.dot(inward)))) * 180 / M_PI);
    EXPECT_LE(fixed.points[i].p.norm(), cfg.max_range + 1e-4);
  }
  for (const ProcessedPoint& p : raw.points)
    worst_raw = std::max(worst_raw, WallDistance(s, t, p.p));
  std::sort(angles.begin(), angles.end());
  std::sort(dists.begin(), dists.end());
  std::printf(
      "de-skew: wall distance median %.2e m, worst %.2e m (without: %.3f m); normal error "
      "median %.2f deg, p95 %.2f deg\n",
      dists[dists.size() / 2], worst, worst_raw, angles[angles.size() / 2],
      angles[angles.size() * 95 / 100]);
  // What remains: voxel centroids sit slightly inside a curved wall, and a constant twist
  // misses the acceleration during the 0.1 s sweep (a t^2 / 2, millimetres).
  EXPECT_LT(dists[dists.size() / 2], 5e-4);
  EXPECT_LT(worst, 5e-3);
  EXPECT_GT(worst_raw, 0.1);
  EXPECT_LT(angles[angles.size() / 2], 2.0);
  EXPECT_LT(angles[angles.size() * 95 / 100],
            7.0);  // measured 4.3°: one-sided neighbourhoods at the band edges
}

// Where the rate changes within a sweep (the flight's turn at the tube's end: up to ~4
// rad/s^2 of yaw acceleration), a constant twist misplaces the returns; the poses at ten
// times over the sweep (what the estimator passes with lidar.deskew_steps: 10) follow it.
// Exact returns, each de-skewed and placed in W from the scan start, against its true place
// from its own time.
TEST(ScanPreprocessor, SteppedDeskewFollowsARateThatChangesWithinTheSweep) {
  const SimSetup s = Make();
  const Pose T_B_L = s.rig.lidar.T_lidar_imu.Inverse();
  double t = 0, best = 0;
  for (double u = 0; u + 0.1 < 20; u += 0.02) {
    const double a = (s.traj->At(u + 0.1).omega_B - s.traj->At(u).omega_B).norm() / 0.1;
    if (a > best) best = a, t = u;
  }
  ASSERT_GT(best, 1.0) << "the flight has no turn";
  LidarSimConfig lc;
  lc.noise_scale = 0;
  const LidarScan scan = SimulateLidarScan(s.scene, *s.traj, s.rig.lidar, lc, t, 0, 1);
  ASSERT_GT(scan.points.size(), 1000u);
  const ScanMotion twist = test::TrueScanMotion(*s.traj, s.rig.lidar, t);
  const ScanMotion stepped = test::TrueScanMotionSteps(*s.traj, s.rig.lidar, t, 10);
  const Pose T_W_L0 = s.traj->At(t).T_W_B * T_B_L;
  auto worst = [&](const ScanMotion& m) {
    double w = 0;
    for (const LidarPoint& lp : scan.points) {
      if (lp.p.norm() > 8) continue;
      Eigen::Matrix3d R;
      Eigen::Vector3d p;
      m.At(lp.t, &R, &p);
      const Eigen::Vector3d est = T_W_L0 * (R * lp.p.cast<double>() + p);
      const Eigen::Vector3d truth = (s.traj->At(t + lp.t).T_W_B * T_B_L) * lp.p.cast<double>();
      w = std::max(w, (est - truth).norm());
    }
    return w;
  };
  const double w_twist = worst(twist), w_stepped = worst(stepped);
  std::printf(
      "turn at %.2f s (%.2f rad/s^2): worst misplacement, constant twist %.2f mm, "
      "10 steps %.3f mm\n",
      t, best, 1e3 * w_twist, 1e3 * w_stepped);
  EXPECT_GT(w_twist, 4e-3);  // alpha T^2 / 8 at up to 8 m
  EXPECT_LT(w_stepped, w_twist / 20);
  // The preprocessor uses the steps: the de-skewed points lie on the wall.
  LidarPreprocessConfig cfg;
  ProcessedScan a, b;
  ASSERT_TRUE(PreprocessScan(scan, s.rig.lidar, cfg, &twist, &a).ok());
  ASSERT_TRUE(PreprocessScan(scan, s.rig.lidar, cfg, &stepped, &b).ok());
  auto p95 = [&](const ProcessedScan& ps) {
    std::vector<double> d;
    for (const ProcessedPoint& p : ps.points) d.push_back(WallDistance(s, t, p.p));
    std::sort(d.begin(), d.end());
    return d[d.size() * 95 / 100];
  };
  EXPECT_LT(p95(b), p95(a));
}

TEST(ScanPreprocessor, NoisyNormalsAndCovariances) {
  const SimSetup s = Make();
  const double t = 6.4;
  const LidarScan scan =
      SimulateLidarScan(s.scene, *s.traj, s.rig.lidar, LidarSimConfig(), t, 0, 2);
  ProcessedScan out;
  const ScanMotion m = test::TrueScanMotion(*s.traj, s.rig.lidar, t);
  ASSERT_TRUE(PreprocessScan(scan, s.rig.lidar, LidarPreprocessConfig(), &m, &out).ok());
  ASSERT_GT(out.points.size(), 1000u);
  // Covariance: 3 cm along the beam.
  const ProcessedPoint& p = out.points[out.points.size() / 2];
  const Eigen::Vector3f er = p.p.normalized();
  EXPECT_NEAR(std::sqrt(er.dot(p.cov * er)), 0.03, 1e-4);
  std::printf("noisy scan: %zu -> %zu points, deskew %.1f ms, voxel %.1f ms, normals %.1f ms\n",
              out.stats.input, out.points.size(), out.stats.ms_deskew, out.stats.ms_voxel,
              out.stats.ms_normals);
}

// The normal's predicted angular sigma against Monte Carlo: k points on an elongated planar
// patch (the worse tilt axis is the short one) with noise along the normal.
TEST(ScanPreprocessor, NormalSigmaMatchesMonteCarlo) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> ux(-0.15, 0.15), uy(-0.05, 0.05);
  std::normal_distribution<double> noise(0, 0.005);  // voxel-averaged 3 cm returns
  const int k = 40;
  double sum_sq = 0, sum_pred = 0;
  const int trials = 2000;
  for (int t = 0; t < trials; ++t) {
    std::vector<Eigen::Vector3d> pts(k);
    for (auto& p : pts) p = Eigen::Vector3d(ux(rng), uy(rng), noise(rng));
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const auto& p : pts) mean += p / k;
    Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
    for (const auto& p : pts) S += (p - mean) * (p - mean).transpose() / k;
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(S);
    Eigen::Vector3d n = es.eigenvectors().col(0);
    if (n.z() < 0) n = -n;
    sum_sq += n.x() * n.x() + n.y() * n.y();  // total tilt, both axes
    // predicted total tilt variance: sigma^2/k (1/lambda_1 + 1/lambda_2); NormalSigma
    // gives the worse axis (lambda_1, the middle eigenvalue).
    const Eigen::Vector3d ev = es.eigenvalues();
    const double worse = NormalSigma(2.5e-5f, ev[0], ev[1], k);
    const double other = NormalSigma(2.5e-5f, ev[0], ev[2], k);
    sum_pred += worse * worse + other * other;
  }
  const double rms = std::sqrt(sum_sq / trials), pred = std::sqrt(sum_pred / trials);
  std::printf("normal tilt rms %.4f rad, predicted %.4f rad\n", rms, pred);
  EXPECT_NEAR(rms / pred, 1.0, 0.05);  // 2000 trials: ~1.6 % standard error
}

TEST(ScanPreprocessor, BadInputIsSkippedOrReported) {
  const SimSetup s = Make();
  LidarScan scan;
  ProcessedScan out;
  ASSERT_TRUE(PreprocessScan(scan, s.rig.lidar, LidarPreprocessConfig(), nullptr, &out).ok());
  EXPECT_TRUE(out.points.empty());
  LidarPoint nan_p, zero_p, far_p, ok_p;
  nan_p.p = Eigen::Vector3f(std::nanf(""), 0, 0);
  far_p.p = Eigen::Vector3f(50, 0, 0);
  ok_p.p = Eigen::Vector3f(1, 0, 0);
  scan.points = {nan_p, zero_p, far_p, ok_p};
  ASSERT_TRUE(PreprocessScan(scan, s.rig.lidar, LidarPreprocessConfig(), nullptr, &out).ok());
  EXPECT_EQ(out.stats.non_finite, 1u);
  EXPECT_EQ(out.stats.zero, 1u);
  EXPECT_EQ(out.stats.out_of_range, 1u);
  EXPECT_EQ(out.stats.no_normal, 1u);  // one point: no neighbourhood for a normal
  LidarPreprocessConfig bad;
  bad.voxel = 0;
  EXPECT_FALSE(PreprocessScan(scan, s.rig.lidar, bad, nullptr, &out).ok());
}

}  // namespace
}  // namespace tunnelsam

#include "frontends/lidar/watson.h"

namespace tunnelsam {
namespace {

// The girdle Watson fit of a preprocessed scan's normals gives the tunnel axis (thesis §7.3).
TEST(ScanPreprocessor, WatsonGirdleOfScanNormalsIsTheTunnelAxis) {
  const SimSetup s = Make();
  const double t = 6.4;
  const LidarScan scan =
      SimulateLidarScan(s.scene, *s.traj, s.rig.lidar, LidarSimConfig(), t, 0, 3);
  const ScanMotion m = test::TrueScanMotion(*s.traj, s.rig.lidar, t);
  for (const char* method : {"knn", "grid"}) {
    LidarPreprocessConfig cfg;
    cfg.normal_method = method;
    ProcessedScan out;
    ASSERT_TRUE(PreprocessScan(scan, s.rig.lidar, cfg, &m, &out).ok());
    std::vector<Eigen::Vector3d> normals;
    for (const ProcessedPoint& p : out.points) normals.push_back(p.n.cast<double>());
    const watson::Fit f = watson::FitMaximumLikelihood(normals);
    const Pose T_W_L = s.traj->At(t).T_W_B * s.rig.lidar.T_lidar_imu.Inverse();
    const Eigen::Vector3d axis_L = T_W_L.q.conjugate() * s.scene.spine().Tangent(0.0);
    const double err = std::acos(std::min(1.0, std::abs(f.mode.dot(axis_L)))) * 180 / M_PI;
    std::printf("%s: girdle fit of %zu noisy normals: axis error %.3f deg, kappa %.1f\n", method,
                normals.size(), err, f.kappa);
    EXPECT_EQ(f.shape, watson::Shape::kGirdle);
    EXPECT_LT(f.kappa, -5);  // the thesis' stop rule says: a tunnel
    // kNN (k = 40): measured 0.15 deg; with k = 20 the neighbourhoods span too few rings
    // and the normals tilt systematically. The grid's ill-defined far normals (next test),
    // unweighted here, give 3.6 deg; the knot fitter weights them by their sigma and
    // refines the axis per knot, and there grid and kNN give the same tangents (fit-scans).
    EXPECT_LT(err, std::string(method) == "knn" ? 1.0 : 4.0);
  }
}

// The grid normals on exact data: good at short range, poor where a block holds only two
// nearly parallel ring segments (long range, rings running along the axis): the PCA plane is
// ill-defined there (measured: 4.5 % of the normals more than 3 deg off perpendicular to the
// axis, p95 9.4 deg). NormalSigma sees it only partly (their median sigma is 2x the rest);
// the knot fitter copes through the sigma floor, the Cauchy loss and the radial residuals
// (its exact-data tangents: 0.2 deg worst with grid, 0.7 deg with kNN).
TEST(ScanPreprocessor, GridNormalsOnExactDataAndTheirSigmas) {
  const SimSetup s = Make();
  LidarSimConfig lc;
  lc.noise_scale = 0;
  const double t = 6.4;
  const LidarScan scan = SimulateLidarScan(s.scene, *s.traj, s.rig.lidar, lc, t, 0, 1);
  const ScanMotion m = test::TrueScanMotion(*s.traj, s.rig.lidar, t);
  LidarPreprocessConfig cfg;
  cfg.normal_method = "grid";
  ProcessedScan out;
  ASSERT_TRUE(PreprocessScan(scan, s.rig.lidar, cfg, &m, &out).ok());
  const Pose T_W_L = s.traj->At(t).T_W_B * s.rig.lidar.T_lidar_imu.Inverse();
  const Eigen::Vector3d axis = s.scene.spine().Tangent(0.0);
  std::vector<double> radial, axial, sigma_bad, sigma_good;
  for (const ProcessedPoint& p : out.points) {
    const Eigen::Vector3d q = T_W_L * p.p.cast<double>();
    const SpinePoint c = s.scene.spine().ClosestPoint(q);
    const Eigen::Vector3d n = T_W_L.q * p.n.cast<double>();
    radial.push_back(std::acos(std::min(1.0, std::abs(n.dot((c.position - q).normalized())))));
    axial.push_back(std::asin(std::min(1.0, std::abs(n.dot(axis)))));
    (axial.back() > 3 * M_PI / 180 ? sigma_bad : sigma_good).push_back(p.normal_sigma);
  }
  auto q = [](std::vector<double> v, double f) {
    std::sort(v.begin(), v.end());
    return v[static_cast<size_t>(f * (v.size() - 1))];
  };
  const double k = 180 / M_PI;
  std::printf(
      "grid normals: vs radial median %.2f p95 %.2f deg; n.t angle median %.3f p95 %.3f deg; "
      "sigma median %.3f rad where n.t > 3 deg (%zu), %.3f rad elsewhere\n",
      k * q(radial, 0.5), k * q(radial, 0.95), k * q(axial, 0.5), k * q(axial, 0.95),
      q(sigma_bad, 0.5), sigma_bad.size(), q(sigma_good, 0.5));
  EXPECT_LT(k * q(radial, 0.5), 2.0);
  EXPECT_LT(k * q(axial, 0.5), 0.5);
  ASSERT_FALSE(sigma_bad.empty());
  EXPECT_LT(double(sigma_bad.size()) / axial.size(), 0.08);
  EXPECT_GT(q(sigma_bad, 0.5), 1.5 * q(sigma_good, 0.5));
}

}  // namespace
}  // namespace tunnelsam

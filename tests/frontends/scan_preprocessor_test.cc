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

// The grid normals' cell index is a dense array over a tube scan's bounding box and a hash
// table where that box is too large. Both must give the same points: a cluster of returns
// far from the tube (an open shaft side) switches the index; the tube's points, their normals
// and sigmas stay (to the float rounding of PCL's voxel centroids, whose summation order
// within a voxel follows an unstable sort).
TEST(ScanPreprocessor, GridNormalsDoNotDependOnTheCellIndex) {
  const SimSetup s = Make();
  const double t = 6.4;
  const LidarScan scan =
      SimulateLidarScan(s.scene, *s.traj, s.rig.lidar, LidarSimConfig(), t, 0, 1);
  LidarScan wide = scan;
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-0.5f, 0.5f);
  for (int i = 0; i < 800; ++i) {  // two 1 m patches of wall 7.5 m away, across the tube
    LidarPoint lp = scan.points.front();
    const float side = i % 2 ? 1.0f : -1.0f;
    lp.p = Eigen::Vector3f(u(rng), side * (5.3f + u(rng)), -side * 5.3f);
    lp.p.z() += 0.2f * lp.p.x();
    wide.points.push_back(lp);
  }
  LidarPreprocessConfig cfg;
  cfg.normal_method = "grid";
  ProcessedScan a, b;
  ASSERT_TRUE(PreprocessScan(scan, s.rig.lidar, cfg, nullptr, &a).ok());
  ASSERT_TRUE(PreprocessScan(wide, s.rig.lidar, cfg, nullptr, &b).ok());
  size_t far = 0;
  std::vector<const ProcessedPoint*> near;
  for (const ProcessedPoint& q : b.points)
    (std::abs(q.p.y()) > 4 ? ++far : (near.push_back(&q), 0));
  EXPECT_GT(far, 20u);
  ASSERT_GT(a.points.size(), 2000u);
  ASSERT_EQ(near.size(), a.points.size());
  auto key = [](const ProcessedPoint* q) {
    return std::make_tuple(std::round(q->p.x() * 1e3), std::round(q->p.y() * 1e3),
                           std::round(q->p.z() * 1e3));
  };
  std::vector<const ProcessedPoint*> pa;
  for (const ProcessedPoint& q : a.points) pa.push_back(&q);
  auto by_key = [&](const ProcessedPoint* x, const ProcessedPoint* y) { return key(x) < key(y); };
  std::sort(pa.begin(), pa.end(), by_key);
  std::sort(near.begin(), near.end(), by_key);
  double dp = 0, dn = 0, ds = 0;
  for (size_t i = 0; i < pa.size(); ++i) {
    dp = std::max(dp, double((pa[i]->p - near[i]->p).norm()));
    dn = std::max(dn, double((pa[i]->n - near[i]->n).norm()));
    ds = std::max(
        ds, double(std::abs(pa[i]->normal_sigma - near[i]->normal_sigma) / pa[i]->normal_sigma));
  }
  EXPECT_LT(dp, 1e-5);
  EXPECT_LT(dn, 1e-4);
  EXPECT_LT(ds, 1e-3);
}

}  // namespace
}  // namespace tunnelsam

namespace tunnelsam {
namespace {

// Range noise must not bias the returns near the sensor (LidarPreprocessConfig::near_range).
// The VLP-16 resting on the straight tube's floor, 20 noisy scans: a circle fitted (centre
// and radius free, as a knot's cross-section is) to the output points within 1 m along the
// axis of the sensor, against the true cross-section. Those points cover only the floor and
// the lower side walls, so a bias of the side walls outwards shows as a wider circle with its
// centre higher. Without the near voxel limit one voxel of a noise tail counted as much as
// one full of returns.
TEST(ScanPreprocessor, RangeNoiseDoesNotBiasTheReturnsNearTheSensor) {
  const SimSetup s = Make();
  const double t = 1.0;  // still on the floor
  ASSERT_LT(s.traj->At(t).v_W.norm(), 1e-6);
  const Pose T_W_L = s.traj->At(t).T_W_B * s.rig.lidar.T_lidar_imu.Inverse();
  const SpinePoint at = s.scene.spine().ClosestPoint(T_W_L.p);
  const Eigen::Vector3d e_y = Eigen::Vector3d::UnitZ().cross(at.tangent).normalized();
  const Eigen::Vector3d e_z = at.tangent.cross(e_y);
  // Centre height above the true axis and radius error of the fitted circle [m].
  auto fit = [&](const LidarPreprocessConfig& cfg, double noise_scale, double* dz, double* dr) {
    LidarSimConfig lc;
    lc.noise_scale = noise_scale;
    std::vector<Eigen::Vector2d> yz;
    for (uint64_t seed = 1; seed <= 20; ++seed) {
      const LidarScan scan = SimulateLidarScan(s.scene, *s.traj, s.rig.lidar, lc, t, 0, seed);
      ProcessedScan out;
      EXPECT_TRUE(PreprocessScan(scan, s.rig.lidar, cfg, nullptr, &out).ok());
      for (const ProcessedPoint& p : out.points) {
        const Eigen::Vector3d d = T_W_L * p.p.cast<double>() - at.position;
        if (std::abs(d.dot(at.tangent)) > 1.0) continue;
        const Eigen::Vector2d q(d.dot(e_y), d.dot(e_z));
        if (std::abs(q.norm() - at.radius) < 0.12) yz.push_back(q);  // no obstacles here
      }
    }
    ASSERT_GT(yz.size(), 2000u);
    Eigen::Vector3d x(0, 0, at.radius);  // centre y, z, radius
    for (int it = 0; it < 20; ++it) {    // Gauss-Newton on the geometric distances
      Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
      Eigen::Vector3d g = Eigen::Vector3d::Zero();
      for (const Eigen::Vector2d& q : yz) {
        const Eigen::Vector2d v = q - x.head<2>();
        const Eigen::Vector3d J(-v.x() / v.norm(), -v.y() / v.norm(), -1.0);
        H += J * J.transpose();
        g += J * (v.norm() - x.z());
      }
      x -= H.ldlt().solve(g);
    }
    *dz = x.y();
    *dr = x.z() - at.radius;
  };
  LidarPreprocessConfig def, off;
  def.near_min_points = 3;
  off.near_min_points = 1;
  double dz_exact, dr_exact, dz_def, dr_def, dz_off, dr_off;  // def: with the limit
  fit(def, 0.0, &dz_exact, &dr_exact);
  fit(def, 1.0, &dz_def, &dr_def);
  fit(off, 1.0, &dz_off, &dr_off);
  std::printf(
      "circle through the returns within 1 m of the resting sensor: centre %.2f mm high, radius "
      "%.2f mm wide (without the near voxel limit: %.2f / %.2f mm; exact returns: %.2f / %.2f "
      "mm)\n",
      dz_def * 1e3, dr_def * 1e3, dz_off * 1e3, dr_off * 1e3, dz_exact * 1e3, dr_exact * 1e3);
  // Measured 10.9 / 8.4 mm against 26.0 / 21.8 mm without (exact: 0.3 / 0.1 mm). The local
  // fit magnifies what the knot chain's neighbours damp in the estimator.
  EXPECT_LT(std::abs(dz_exact), 1e-3);
  EXPECT_LT(std::abs(dz_def), 0.5 * std::abs(dz_off));
  EXPECT_LT(std::abs(dr_def), 0.5 * std::abs(dr_off));
  // What the limit drops, and that a sparser scanner (2 deg azimuth steps, one or two returns
  // in a near voxel) keeps every return.
  for (const double step : {0.2, 2.0}) {
    LidarSimConfig lc;
    lc.azimuth_step_deg = step;
    const LidarScan scan = SimulateLidarScan(s.scene, *s.traj, s.rig.lidar, lc, t, 0, 1);
    ProcessedScan with, without;
    ASSERT_TRUE(PreprocessScan(scan, s.rig.lidar, def, nullptr, &with).ok());
    ASSERT_TRUE(PreprocessScan(scan, s.rig.lidar, off, nullptr, &without).ok());
    std::printf("azimuth step %.1f deg: %zu returns, %zu dropped near the sensor\n", step,
                with.stats.input, with.stats.sparse_near);
    EXPECT_EQ(without.stats.sparse_near, 0u);
    if (step < 1) {
      EXPECT_GT(with.stats.sparse_near, with.stats.input / 100);
      EXPECT_LT(with.stats.sparse_near, with.stats.input / 5);
    } else {
      EXPECT_EQ(with.stats.sparse_near, 0u);
      EXPECT_EQ(with.points.size(), without.points.size());
    }
  }
}

}  // namespace
}  // namespace tunnelsam

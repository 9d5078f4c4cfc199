// Tags in the tunnel estimator (issue 7) on a simulated center-hill flight along the level tag
// line (lidar + IMU with realistic noise, 26 s, turning after ~15 m so tags are in view the
// whole way): tag detections are the true corners of the scene's tags projected into the
// rig's four cameras at half resolution (640 x 512, what `simulate --camera-scale 0.5`
// renders and libapriltag detects; range <= 6 m, viewing angle >= 15 deg, area >= 50 px^2),
// with 0.5 px noise and libapriltag's +0.5 px pixel convention. Against ground truth (the
// estimator's world = its first keyframe, so truth is mapped through that keyframe), on four
// seeds of the flight (scene, trajectory and sensor noise; the window is chaotic, one seed
// decides little):
// - batch axial error <= 5 cm on every keyframe with tags in view; window (real-time and
//   final) RMS <= 5 cm; the window's maxima (real-time and final) are the drift of the
//   take-off before the first tag (unknown tags cannot remove it): they must not grow by more
//   than 2 cm once tags are in view, and that drift must stay <= 12 cm (10.9 cm on seed 3
//   since the cylinder residuals lost their false axial information beyond a segment's end,
//   issue 6; 9.5 cm before);
// - the tag map (batch) against the true tags and its own covariances: every tag the batch
//   determines to 2 cm within 5 cm, every tag within 5 sigma (Mahalanobis);
// - without tags (factors.tags off), seed 1 drifts more axially (printed, asserted larger
//   than with tags);
// - with the scene's tags as a surveyed map (Estimator::SetTagMap), against the truth through
//   the map's registration alone: axial error <= 5 cm on every keyframe with tags in view
//   (real-time, window, batch) — issue 7's acceptance;
// - bad detections (unknown camera, NaN corners, out-of-order images) are errors.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <cstdio>
#include <map>
#include <optional>
#include <random>

#include "datasets/lidar_simulator.h"
#include "solvers/estimator.h"
#include "tests/sim_flight.h"

namespace tunnelsam {
namespace {

struct Flight {
  Scene scene;
  std::unique_ptr<Trajectory> traj;
  Rig rig;
  std::vector<CameraModel> models;  // half resolution
};

// Seed 1 is the flight the tests use; others (scene, flight, sensor noise) for the sweep.
std::unique_ptr<Flight> MakeFlight(int seed = 1) {
  auto f = std::make_unique<Flight>();
  SceneConfig sc;
  EXPECT_TRUE(SceneConfig::FromPreset("center-hill", &sc).ok());
  EXPECT_TRUE(Scene::Build(sc, seed, &f->scene).ok());
  FlightConfig fc;
  fc.reach_gate = false;  // turn early: stay along the tag line
  FlightSummary sum;
  EXPECT_TRUE(PlanFlight(f->scene.spine(), 26.0, fc, seed, &f->traj, &sum).ok());
  EXPECT_TRUE(LoadRig(BuiltinRigDir("penstock-quad"), &f->rig).ok());
  for (const CameraCalibration& c : f->rig.cameras) {
    CameraModel m;
    EXPECT_TRUE(c.model.Scaled(0.5, &m).ok());
    f->models.push_back(m);
  }
  std::printf("flight: s %.1f -> %.1f m, %zu tags in the scene\n", sum.s_start, sum.s_turn,
              f->scene.tags().size());
  return f;
}

// What libapriltag would report for camera c at flight time t (true corners + noise).
std::vector<TagDetection> Detect(const Flight& f, int c, double t, std::mt19937* rng) {
  std::normal_distribution<double> n(0, 0.5);
  const Pose T_W_C = f.traj->At(t).T_W_B * f.rig.cameras[c].T_cam_imu->Inverse();
  const Pose T_C_W = T_W_C.Inverse();
  std::vector<TagDetection> out;
  for (size_t k = 0; k < f.scene.tags().size(); ++k) {
    const SceneTag& tag = f.scene.tags()[k];
    const Eigen::Vector3d to_cam = T_W_C.p - tag.T_W_tag.p;
    const double range = to_cam.norm();
    const Eigen::Vector3d normal = tag.T_W_tag.q * Eigen::Vector3d::UnitZ();
    if (range > 6.0 ||
        std::asin(std::clamp(normal.dot(to_cam) / range, -1.0, 1.0)) < 15 * M_PI / 180) {
      continue;
    }
    TagDetection d;
    d.id = tag.id;
    const std::array<Eigen::Vector3d, 4> corners = f.scene.TagCorners(static_cast<int>(k));
    bool ok = true;
    for (int i = 0; i < 4 && ok; ++i) {
      const Eigen::Vector3d X = T_C_W * corners[i];
      ok = X.z() > 0.1 && f.models[c].Project(X, &d.corners[i]) &&
           f.models[c].InImage(d.corners[i], 3);
      d.corners[i] += Eigen::Vector2d(0.5 + n(*rng), 0.5 + n(*rng));
    }
    if (!ok) continue;
    const Eigen::Vector2d a = d.corners[2] - d.corners[0], b = d.corners[3] - d.corners[1];
    d.area = 0.5 * std::abs(a.x() * b.y() - a.y() * b.x());
    if (d.area < 50) continue;
    out.push_back(d);
  }
  return out;
}

struct Result {
  std::optional<Pose> T_W_M;  // the tag map's registration (with a map)
  std::vector<KeyframeEstimate> window, batch;
  std::vector<TagPose> tags;
  std::map<int, Eigen::Matrix<double, 6, 6>> tag_cov;
  int observations = 0;
};

// The sensor streams once for both runs.
struct Streams {
  std::vector<ImuSample> imu;
  std::vector<LidarScan> scans;                                // 10 Hz
  std::vector<std::vector<std::vector<TagDetection>>> frames;  // 20 Hz x camera
};

Streams MakeStreams(const Flight& f, int seed = 1) {
  Streams s;
  EXPECT_TRUE(SimulateImu(*f.traj, f.rig.imu, ImuSimConfig(), 2 + seed, 0,
                          [&](const ImuSample& m, const GroundTruthState&) {
                            s.imu.push_back(m);
                            return Status::Ok();
                          })
                  .ok());
  const double dur = f.traj->duration();
  for (int i = 0; i + 1 < static_cast<int>(dur * 10); ++i) {
    s.scans.push_back(SimulateLidarScan(f.scene, *f.traj, f.rig.lidar, LidarSimConfig(), 0.1 * i,
                                        std::llround(0.1 * i * 1e9), 100 * seed + i));
  }
  std::mt19937 rng(6 + seed);
  for (int i = 0; i + 1 < static_cast<int>(dur * 20); ++i) {
    s.frames.emplace_back();
    for (int c = 0; c < static_cast<int>(f.models.size()); ++c) {
      s.frames.back().push_back(Detect(f, c, 0.05 * i, &rng));
    }
  }
  return s;
}

Result RunFlight(const Flight& f, const Streams& in, bool with_tags,
                 const std::map<int, Pose>* tag_map = nullptr,
                 const EstimatorConfig& base = EstimatorConfig()) {
  EstimatorConfig cfg = base;
  cfg.factors.tags.enabled = with_tags;
  std::vector<CameraCalibration> cams = f.rig.cameras;
  for (size_t c = 0; c < cams.size(); ++c) cams[c].model = f.models[c];
  Estimator est(cfg, f.rig.imu, f.rig.lidar);
  EXPECT_TRUE(est.SetCameras(cams).ok());
  if (tag_map) {
    EXPECT_TRUE(est.SetTagMap(*tag_map).ok());
  }
  size_t next_imu = 0, next_scan = 0, next_frame = 0;
  const std::vector<ImuSample>& imu = in.imu;
  while (next_scan < in.scans.size() || next_frame < in.frames.size()) {
    const int64_t ts = next_scan < in.scans.size() ? in.scans[next_scan].t_ns : INT64_MAX;
    const int64_t tf = next_frame < in.frames.size()
                           ? std::llround(0.05 * static_cast<double>(next_frame) * 1e9)
                           : INT64_MAX;
    const int64_t t_ns = std::min(ts, tf);
    while (next_imu < imu.size() && imu[next_imu].t_ns <= t_ns) {
      EXPECT_TRUE(est.AddImu(imu[next_imu++]).ok());
    }
    if (ts <= tf) {
      EXPECT_TRUE(est.AddLidarScan(in.scans[next_scan++]).ok());
    } else {
      for (int c = 0; c < static_cast<int>(cams.size()); ++c) {
        EXPECT_TRUE(est.AddTagDetections(c, t_ns, in.frames[next_frame][c]).ok());
      }
      ++next_frame;
    }
  }
  while (next_imu < imu.size()) EXPECT_TRUE(est.AddImu(imu[next_imu++]).ok());
  est.Flush();
  Result r;
  for (const ScanReport& rep : est.TakeReports()) r.observations += rep.tag_observations;
  r.window = est.Keyframes();
  r.T_W_M = est.TagMapRegistration();
  BatchReport br;
  EXPECT_TRUE(est.SolveBatch(&br).ok());
  r.batch = est.Keyframes();
  r.tags = est.Tags();
  r.tag_cov = est.TagCovariances();
  return r;
}

// Truth <- estimator world, through the first keyframe.
Pose TruthFromWorld(const Flight& f, const std::vector<KeyframeEstimate>& kfs) {
  return f.traj->At(kfs.front().t_ns * 1e-9).T_W_B * kfs.front().T_W_B.Inverse();
}

struct AxialStats {
  double rms = 0, max = 0;
  double first = 0;  // at the first keyframe with tags
  int n = 0;
};

AxialStats Axial(const Flight& f, const std::vector<KeyframeEstimate>& kfs, const Pose& T_true_W,
                 bool realtime, const std::vector<KeyframeEstimate>& tagged) {
  AxialStats s;
  for (size_t i = 0; i < kfs.size(); ++i) {
    if (tagged[i].tag_observations == 0) continue;
    const Eigen::Vector3d p_true = f.traj->At(kfs[i].t_ns * 1e-9).T_W_B.p;
    const Eigen::Vector3d p = T_true_W * (realtime ? kfs[i].T_W_B_realtime : kfs[i].T_W_B).p;
    const SpinePoint sp = f.scene.spine().ClosestPoint(p_true);
    const double e = sp.tangent.dot(p - p_true);
    if (s.n == 0) s.first = e;
    s.rms += e * e;
    s.max = std::max(s.max, std::abs(e));
    ++s.n;
  }
  if (s.n > 0) s.rms = std::sqrt(s.rms / s.n);
  return s;
}

TEST(EstimatorTags, AxialErrorWithTagsInViewOnASimulatedFlight) {
  std::unique_ptr<Flight> f;
  Streams streams;
  Result with;
  AxialStats rt, win;                      // seed 1's, for the comparisons below
  for (int seed = 4; seed >= 1; --seed) {  // seed 1 last: used below
    f = MakeFlight(seed);
    streams = MakeStreams(*f, seed);
    with = RunFlight(*f, streams, true);
    ASSERT_GT(with.window.size(), 200u);
    EXPECT_GT(with.observations, 1000);
    const Pose T = TruthFromWorld(*f, with.window);
    rt = Axial(*f, with.window, T, true, with.window);
    win = Axial(*f, with.window, T, false, with.window);
    const AxialStats bat =
        Axial(*f, with.batch, TruthFromWorld(*f, with.batch), false, with.window);
    std::printf(
        "seed %d with tags (%d observations, %zu tags, %d of %zu keyframes see tags): axial "
        "error RMS / max / at the first keyframe with tags [cm]: real-time %.1f / %.1f / %.1f, "
        "window %.1f / %.1f / %.1f, batch %.1f / %.1f / %.1f\n",
        seed, with.observations, with.tags.size(), win.n, with.window.size(), 100 * rt.rms,
        100 * rt.max, 100 * rt.first, 100 * win.rms, 100 * win.max, 100 * win.first, 100 * bat.rms,
        100 * bat.max, 100 * bat.first);
    EXPECT_GT(win.n, 120);
    EXPECT_LE(rt.rms, 0.05) << "seed " << seed;
    EXPECT_LE(win.rms, 0.05) << "seed " << seed;
    EXPECT_LE(win.max, std::abs(win.first) + 0.02) << "seed " << seed;
    EXPECT_LE(rt.max, std::abs(rt.first) + 0.02) << "seed " << seed;
    EXPECT_LE(std::abs(rt.first), 0.12) << "seed " << seed;
    EXPECT_LE(std::abs(win.first), 0.12) << "seed " << seed;
    EXPECT_LE(bat.max, 0.05) << "seed " << seed;
    // The tag map against the scene's tags (batch frame) and the batch's covariances: a tag
    // the batch determines (position sigma <= 2 cm along every axis) within 5 cm; every tag
    // within 5 of its own sigmas (Mahalanobis distance of the world-frame position; chi^2 with
    // 3 dof exceeds 25 with probability 1.5e-5). The last tags of the line are seen only from
    // 4-6 m at 15-20 deg, and the batch says so (seed 3's tag 12: sigma 42 cm along the axis).
    const Pose Tb = TruthFromWorld(*f, with.batch);
    double max_determined = 0, max_mahalanobis = 0;
    int determined = 0, worst = -1;
    for (const TagPose& t : with.tags) {
      ASSERT_LT(t.id, static_cast<int>(f->scene.tags().size()));
      const Eigen::Vector3d d = Tb * t.T_body_tag.p - f->scene.tags()[t.id].T_W_tag.p;
      ASSERT_TRUE(with.tag_cov.count(t.id)) << "tag " << t.id;
      const Eigen::Matrix3d R = (Tb.q * t.T_body_tag.q).toRotationMatrix();
      const Eigen::Matrix3d S = R * with.tag_cov.at(t.id).block<3, 3>(3, 3) * R.transpose();
      const double sigma_max =
          std::sqrt(Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(S).eigenvalues().maxCoeff());
      const double m = std::sqrt(d.dot(S.ldlt().solve(d)));
      if (m > max_mahalanobis) worst = t.id;
      max_mahalanobis = std::max(max_mahalanobis, m);
      if (sigma_max <= 0.02) {
        ++determined;
        max_determined = std::max(max_determined, d.norm());
      }
      std::printf("seed %d tag %2d: error %.1f cm, largest sigma %.1f cm, Mahalanobis %.2f\n", seed,
                  t.id, 100 * d.norm(), 100 * sigma_max, m);
    }
    std::printf(
        "seed %d tag map (batch): %zu tags, %d determined to 2 cm: max error %.1f cm; largest "
        "Mahalanobis distance %.2f (tag %d)\n",
        seed, with.tags.size(), determined, 100 * max_determined, max_mahalanobis, worst);
    EXPECT_GE(determined, 10) << "seed " << seed;
    EXPECT_LE(max_determined, 0.05) << "seed " << seed;
    EXPECT_LE(max_mahalanobis, 5.0) << "seed " << seed;
  }

  const Result without = RunFlight(*f, streams, false);
  const Pose T0 = TruthFromWorld(*f, without.window);
  const AxialStats rt0 = Axial(*f, without.window, T0, true, with.window);
  const AxialStats bat0 =
      Axial(*f, without.batch, TruthFromWorld(*f, without.batch), false, with.window);
  std::printf(
      "without tags, same keyframes: axial error RMS / max [cm]: real-time %.1f / %.1f, batch "
      "%.1f / %.1f\n",
      100 * rt0.rms, 100 * rt0.max, 100 * bat0.rms, 100 * bat0.max);
  ASSERT_EQ(without.window.size(), with.window.size());
  EXPECT_GT(rt0.max, rt.max);

  // Localisation against a surveyed tag map (the scene's tags, in the truth frame): once
  // registered, every view fixes the robot to the map; scored against the truth through
  // the registration alone (no alignment to the truth at all).
  std::map<int, Pose> survey;
  for (const SceneTag& t : f->scene.tags()) survey[t.id] = t.T_W_tag;
  const Result mapped = RunFlight(*f, streams, true, &survey);
  ASSERT_TRUE(mapped.T_W_M.has_value());
  const Pose Tm = mapped.T_W_M->Inverse();
  const AxialStats rt_m = Axial(*f, mapped.window, Tm, true, mapped.window);
  const AxialStats win_m = Axial(*f, mapped.window, Tm, false, mapped.window);
  const AxialStats bat_m = Axial(*f, mapped.batch, Tm, false, mapped.window);
  std::printf(
      "with the surveyed tag map: axial error RMS / max / at the first keyframe with tags [cm]: "
      "real-time %.1f / %.1f / %.1f, window %.1f / %.1f / %.1f, batch %.1f / %.1f / %.1f\n",
      100 * rt_m.rms, 100 * rt_m.max, 100 * rt_m.first, 100 * win_m.rms, 100 * win_m.max,
      100 * win_m.first, 100 * bat_m.rms, 100 * bat_m.max, 100 * bat_m.first);
  // Issue 7's acceptance (axial error <= 5 cm while tags are in view), on every keyframe with
  // tags, against the truth without any alignment: met with the surveyed map, in the window
  // as it ran (real-time), the final window and the batch.
  EXPECT_GE(win_m.n, win.n - 5);
  for (const AxialStats* s : {&rt_m, &win_m, &bat_m}) {
    EXPECT_LE(s->max, 0.05);
    EXPECT_LE(s->rms, 0.02);
  }
  EXPECT_LT(win_m.max, win.max);
}

// Not a test (run with --gtest_also_run_disabled_tests): the window's estimate is chaotic
// (rounding-level changes move it by centimetres), so settings are compared over seeds of the
// same kind of flight rather than on one. Prints the axial error in view per seed, with and
// without tags, for the defaults (1 m knots, +-0.5 m slabs, the knot fits' prediction prior),
// the defaults until 2026-12-24 (0.5 m knots, +-0.5 m slabs, no prior) and tunnel_tags.revisit
// "fresh" (a frozen tag seen again is re-initialised; "constant", a fixed landmark, is the
// default since 2026-12-25); docs/ESTIMATOR.md and
// docs/TAGS.md have the tables.
TEST(EstimatorTags, DISABLED_SeedSweep) {
  EstimatorConfig half;
  half.map.chord = 0.5;
  half.knots.slab = 1.0;
  half.knots.prediction_sigma_deg = 0;
  half.knots.prediction_sigma_radius = 0;
  EstimatorConfig revisit;
  revisit.tags.revisit = "fresh";
  const std::pair<const char*, EstimatorConfig> configs[] = {
      {"defaults", EstimatorConfig()}, {"0.5 m", half}, {"fresh", revisit}};
  for (int seed = 1; seed <= 6; ++seed) {
    const auto f = MakeFlight(seed);
    const Streams streams = MakeStreams(*f, seed);
    for (const auto& [name, cfg] : configs) {
      const Result r = RunFlight(*f, streams, true, nullptr, cfg);
      const Pose T = TruthFromWorld(*f, r.window);
      const AxialStats rt = Axial(*f, r.window, T, true, r.window);
      const AxialStats win = Axial(*f, r.window, T, false, r.window);
      const AxialStats bat = Axial(*f, r.batch, TruthFromWorld(*f, r.batch), false, r.window);
      const Result n = RunFlight(*f, streams, false, nullptr, cfg);
      const AxialStats rt0 = Axial(*f, n.window, TruthFromWorld(*f, n.window), true, r.window);
      std::printf(
          "seed %d %-8s: %d keyframes in view; axial RMS / max / first [cm]: real-time %.1f / "
          "%.1f / %.1f, window %.1f / %.1f, batch %.1f / %.1f; without tags real-time %.1f / "
          "%.1f\n",
          seed, name, win.n, 100 * rt.rms, 100 * rt.max, 100 * rt.first, 100 * win.rms,
          100 * win.max, 100 * bat.rms, 100 * bat.max, 100 * rt0.rms, 100 * rt0.max);
    }
  }
}

TEST(EstimatorTags, BadDetectionsAreErrors) {
  Estimator est{EstimatorConfig{}, ImuCalibration{}, LidarCalibration{}};
  TagDetection d;
  d.id = 3;
  d.area = 400;
  for (int i = 0; i < 4; ++i) d.corners[i] = Eigen::Vector2d(10 + 20 * (i % 2), 10 + 20 * (i / 2));
  EXPECT_FALSE(est.AddTagDetections(0, 0, {d}).ok());  // no cameras set
  GrayImage img;
  EXPECT_FALSE(est.AddImage(0, 0, img).ok());
  CameraCalibration cam;
  EXPECT_FALSE(est.SetCameras({cam}).ok());  // no T_cam_imu
  cam.T_cam_imu = Pose();
  EstimatorConfig bad_cfg;
  bad_cfg.tags.marginalise_min_keyframes = -2;
  Estimator bad_est{bad_cfg, ImuCalibration{}, LidarCalibration{}};
  const Status st = bad_est.SetCameras({cam});
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("tunnel_tags"), std::string::npos) << st.message();
  ASSERT_TRUE(est.SetCameras({cam}).ok());
  EXPECT_FALSE(est.AddTagDetections(1, 0, {d}).ok());  // unknown camera
  EXPECT_TRUE(est.AddTagDetections(0, 100, {d}).ok());
  EXPECT_FALSE(est.AddTagDetections(0, 100, {d}).ok());  // not after the previous image
  TagDetection bad = d;
  bad.corners[2].x() = std::nan("");
  EXPECT_FALSE(est.AddTagDetections(0, 200, {bad}).ok());
  EXPECT_FALSE(est.AddImage(0, 300, img).ok());  // empty image
  // A tag map with a NaN pose is refused; a valid one is taken.
  Estimator mapped{EstimatorConfig{}, ImuCalibration{}, LidarCalibration{}};
  std::map<int, Pose> tag_map = {{1, Pose()}};
  tag_map[2].p.x() = std::nan("");
  const Status sm = mapped.SetTagMap(tag_map);
  EXPECT_FALSE(sm.ok());
  EXPECT_NE(sm.message().find("tag 2"), std::string::npos) << sm.message();
  tag_map.erase(2);
  EXPECT_TRUE(mapped.SetTagMap(tag_map).ok());
  EXPECT_FALSE(mapped.TagMapRegistration().has_value());
  EstimatorConfig bad_map;
  bad_map.tags.map_min_tags = 0;
  std::string why;
  EXPECT_FALSE(bad_map.tags.IsValid(&why));
}

}  // namespace
}  // namespace tunnelsam

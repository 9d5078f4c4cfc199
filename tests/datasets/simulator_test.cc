#include "datasets/simulator.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <filesystem>
#include <fstream>

#include "core/io/dataset.h"
#include "datasets/camera_renderer.h"
#include "datasets/lidar_simulator.h"
#include "datasets/scene.h"
#include "frontends/tags/tag_detector.h"
#include "tests/test_util.h"

namespace tunnelsam {
namespace {

Scene BuildScene(const std::string& preset, uint64_t seed = 3) {
  SceneConfig c;
  EXPECT_TRUE(SceneConfig::FromPreset(preset, &c).ok());
  Scene s;
  const Status st = Scene::Build(c, seed, &s);
  EXPECT_TRUE(st.ok()) << st.message();
  return s;
}

double InclineDeg(const Eigen::Vector3d& t) { return std::asin(t.z()) * 180 / M_PI; }

TEST(Scene, PresetsHaveTheirGeometry) {
  {
    const Scene s = BuildScene("center-hill");
    const KnotChain& c = s.spine();
    EXPECT_NEAR(c.knot(c.back_id()).rho, 1.5, 1e-12);  // 3 m diameter
    EXPECT_NEAR(c.Radius(c.front_id()), 1.2, 1e-12);   // the cone's bottom end
    EXPECT_NEAR(InclineDeg(c.Tangent(c.ParameterAtArcLength(10))), 0, 1e-9);
    EXPECT_NEAR(InclineDeg(c.knot(c.back_id()).t), 30, 1e-6);
    // >= 40 m level, >= 40 m at 30°.
    double level = 0, inclined = 0;
    for (double s0 = 0; s0 + 0.1 < c.length(); s0 += 0.1) {
      const double a = InclineDeg(c.Tangent(c.ParameterAtArcLength(s0)));
      if (std::abs(a) < 1e-6) level += 0.1;
      if (std::abs(a - 30) < 1e-6) inclined += 0.1;
    }
    EXPECT_GE(level, 40);
    EXPECT_GE(inclined, 40);
    EXPECT_FALSE(s.tags().empty());
    EXPECT_EQ(s.obstacles().size(), 2u + 2u * 4u);  // 2 people, 2 scaffolds of 4 poles
  }
  {
    const Scene s = BuildScene("glen-canyon");
    const KnotChain& c = s.spine();
    EXPECT_NEAR(c.knot(c.back_id()).rho, 2.5, 1e-12);
    EXPECT_NEAR(InclineDeg(c.knot(c.back_id()).t), 60, 1e-6);
    EXPECT_GT(c.length(), 240);
    EXPECT_LT(c.length(), 270);
  }
  {
    const Scene s = BuildScene("corridor");
    EXPECT_TRUE(s.rectangular());
    EXPECT_NEAR(s.spine().length(), 42, 0.5);
    // From the centre, the side walls are 1.25 m away and floor/ceiling 1.5 m.
    const Eigen::Vector3d o = s.spine().Position(20);
    RayHint h;
    EXPECT_NEAR(s.Intersect(o, Eigen::Vector3d(0, 1, 0), 10, h)->range, 1.25, 1e-9);
    EXPECT_NEAR(s.Intersect(o, Eigen::Vector3d(0, 0, -1), 10, h)->range, 1.5, 1e-9);
  }
  {
    const Scene s = BuildScene("straight");
    EXPECT_TRUE(s.tags().empty());
    EXPECT_TRUE(s.obstacles().empty());
  }
  SceneConfig bad;
  EXPECT_FALSE(SceneConfig::FromPreset("moon-base", &bad).ok());
  bad.diameter = -1;
  Scene s;
  EXPECT_FALSE(Scene::Build(bad, 1, &s).ok());
}

// Distance of a world point to the nearest scene surface (wall, gate, obstacle, tag).
double SurfaceDistance(const Scene& sc, const Eigen::Vector3d& q) {
  const KnotChain& c = sc.spine();
  const SpinePoint p = c.ClosestPoint(q);
  double best = std::abs(p.distance - p.radius);
  const Knot& end = c.knot(c.back_id());
  best = std::min(best, std::abs((q - end.r).dot(end.t)));
  for (const SceneCylinder& cy : sc.obstacles()) {
    const Eigen::Vector3d w = (cy.b - cy.a).normalized();
    const double along = (q - cy.a).dot(w);
    const double radial = (q - cy.a - along * w).norm();
    const double h = (cy.b - cy.a).norm();
    double d = std::abs(radial - cy.radius);
    if (along < -1e-9 || along > h + 1e-9) d = 1e9;
    if (radial <= cy.radius + 1e-9) d = std::min({d, std::abs(along), std::abs(along - h)});
    best = std::min(best, d);
  }
  for (const SceneTag& t : sc.tags()) {
    const Eigen::Vector3d l = t.T_W_tag.Inverse() * q;
    if (std::abs(l.x()) < t.size && std::abs(l.y()) < t.size)
      best = std::min(best, std::abs(l.z()));
  }
  return best;
}

std::unique_ptr<Trajectory> Flight(const Scene& s, double duration) {
  std::unique_ptr<Trajectory> t;
  FlightSummary sum;
  EXPECT_TRUE(PlanFlight(s.spine(), duration, FlightConfig(), 5, &t, &sum).ok());
  return t;
}

TEST(LidarSimulator, ExactPointsLieOnTheSceneAtTheirOwnTimestamps) {
  const Scene sc = BuildScene("center-hill");
  const auto traj = Flight(sc, 30);
  Rig rig;
  ASSERT_TRUE(LoadRig(BuiltinRigDir("penstock-quad"), &rig).ok());
  LidarSimConfig cfg;
  cfg.noise_scale = 0;
  cfg.azimuth_step_deg = 0.4;
  const Pose T_B_L = rig.lidar.T_lidar_imu.Inverse();
  size_t checked = 0, gate = 0;
  for (double t0 : {8.0, 16.5}) {  // flying fast; near the gate
    LidarScanStats st;
    const LidarScan scan = SimulateLidarScan(sc, *traj, rig.lidar, cfg, t0, 0, 1, &st);
    ASSERT_GT(scan.points.size(), 1000u);
    EXPECT_EQ(st.dropped, 0u);
    double worst = 0;
    for (size_t i = 0; i < scan.points.size(); i += 7) {
      const LidarPoint& p = scan.points[i];
      const Pose T_W_L = traj->At(t0 + p.t).T_W_B * T_B_L;
      const Eigen::Vector3d q = T_W_L * p.p.cast<double>();
      worst = std::max(worst, SurfaceDistance(sc, q));
      const Knot& end = sc.spine().knot(sc.spine().back_id());
      gate += std::abs((q - end.r).dot(end.t)) < 1e-4;
      ++checked;
    }
    EXPECT_LT(worst, 1e-5) << "scan at " << t0;
    // Motion during the sweep matters: the last firing is 0.1 s after the first.
    EXPECT_GT(scan.points.back().t, 0.09);
  }
  EXPECT_GT(checked, 1000u);
  EXPECT_GT(gate, 10u) << "the lidar sees the gate when close to it";
}

TEST(LidarSimulator, NoiseAndDropouts) {
  const Scene sc = BuildScene("center-hill");
  const auto traj = Flight(sc, 30);
  Rig rig;
  ASSERT_TRUE(LoadRig(BuiltinRigDir("penstock-quad"), &rig).ok());
  LidarSimConfig cfg;
  LidarScanStats st;
  const LidarScan scan = SimulateLidarScan(sc, *traj, rig.lidar, cfg, 8.0, 0, 2, &st);
  EXPECT_GT(st.dropped, 0u);
  EXPECT_GT(st.returned, 0.7 * st.fired);
  // Range noise: wall residuals spread like the datasheet's 3 cm.
  double sum2 = 0;
  size_t n = 0;
  const Pose T_B_L = rig.lidar.T_lidar_imu.Inverse();
  for (size_t i = 0; i < scan.points.size(); i += 5) {
    const Eigen::Vector3d q =
        (traj->At(8.0 + scan.points[i].t).T_W_B * T_B_L) * scan.points[i].p.cast<double>();
    const double d = SurfaceDistance(sc, q);
    if (d < 0.2) sum2 += d * d, ++n;
  }
  EXPECT_NEAR(std::sqrt(sum2 / n), 0.03, 0.012);
}

TEST(CameraRenderer, WallPixelsBackProjectToTheWall) {
  const Scene sc = BuildScene("center-hill");
  const auto traj = Flight(sc, 30);
  Rig rig;
  ASSERT_TRUE(LoadRig(BuiltinRigDir("penstock-quad"), &rig).ok());
  CameraModel cam;
  ASSERT_TRUE(rig.cameras[0].model.Scaled(0.1, &cam).ok());
  const Pose T_W_C = traj->At(8.0).T_W_B * rig.cameras[0].T_cam_imu->Inverse();
  std::vector<float> ranges;
  CameraRenderConfig rc;
  const GrayImage img = RenderCameraImage(sc, cam, T_W_C, rc, 0, 0.0, &ranges);
  size_t n = 0;
  for (int y = 0; y < img.height; y += 3) {
    for (int x = 0; x < img.width; x += 3) {
      const float r = ranges[y * img.width + x];
      if (r <= 0) continue;
      Eigen::Vector3d ray;
      ASSERT_TRUE(cam.Unproject(Eigen::Vector2d(x, y), &ray));
      const Eigen::Vector3d q = T_W_C * (static_cast<double>(r) * ray);
      EXPECT_LT(SurfaceDistance(sc, q), 1e-4);  // float range storage
      Eigen::Vector2d uv;
      ASSERT_TRUE(cam.Project(T_W_C.Inverse() * q, &uv));
      EXPECT_LT((uv - Eigen::Vector2d(x, y)).norm(), 1e-6);
      ++n;
    }
  }
  EXPECT_GT(n, 200u);
  // Mist washes the image out: lower contrast, brighter.
  const GrayImage misty = RenderCameraImage(sc, cam, T_W_C, rc, 0, 0.9);
  auto stats = [](const GrayImage& g) {
    double m = 0, v = 0;
    size_t k = 0;
    for (uint8_t p : g.data)
      if (p) m += p, v += p * p, ++k;
    m /= k;
    return std::make_pair(m, std::sqrt(v / k - m * m));
  };
  EXPECT_GT(stats(misty).first, stats(img).first);
  EXPECT_LT(stats(misty).second, stats(img).second);
}

// A rendered tag is found by libapriltag with corners within 0.5 px of the projected truth.

// libapriltag reports corners with pixel centres at +0.5 (measured here: 0.27 px with the
// shift, 0.85 px without); tunnelsam, like OpenCV, puts them at integers.
constexpr double kOffset = 0.5;
TEST(CameraRenderer, RenderedTagIsDetectedAtItsTrueCorners) {
  const Scene sc = BuildScene("center-hill");
  ASSERT_FALSE(sc.tags().empty());
  const SceneTag& tag = sc.tags()[0];  // first tag of the level line
  CameraModel cam;
  ASSERT_TRUE(CameraModel::Create(
                  DistortionModel::kEquidistant, Eigen::Vector4d(470.3, 470.5, 639.7, 511.4),
                  {-0.013211, -0.00988947, 0.0121051, -0.00452971}, 1280, 1024, &cam)
                  .ok());
  // Camera 0.9 m in front of the tag, looking at it, slightly off-axis and rolled.
  const Eigen::Matrix3d R_W_tag = tag.T_W_tag.R();
  const Eigen::Vector3d c = tag.T_W_tag.p + 0.9 * R_W_tag.col(2) + 0.1 * R_W_tag.col(0);
  Eigen::Matrix3d R_W_C;
  R_W_C.col(2) = (tag.T_W_tag.p - c).normalized();
  R_W_C.col(0) =
      (R_W_tag.col(0) + 0.2 * R_W_tag.col(1)).cross(R_W_C.col(2)).cross(R_W_C.col(2)).normalized() *
      -1;
  R_W_C.col(1) = R_W_C.col(2).cross(R_W_C.col(0));
  const Pose T_W_C(R_W_C, c);
  // Render only a window around the tag (the mask skips every other pixel's rays).
  std::vector<uint8_t> mask(1280 * 1024, 0);
  Eigen::Vector2d centre;
  ASSERT_TRUE(cam.Project(T_W_C.Inverse() * tag.T_W_tag.p, &centre));
  for (int y = std::max(0, int(centre.y()) - 110); y < std::min(1024, int(centre.y()) + 110); ++y) {
    for (int x = std::max(0, int(centre.x()) - 110); x < std::min(1280, int(centre.x()) + 110);
         ++x) {
      mask[y * 1280 + x] = 255;
    }
  }
  ASSERT_TRUE(cam.SetMask(1280, 1024, mask).ok());
  CameraRenderConfig rc;
  rc.supersample = 3;
  rc.noise_sigma = 1.0;
  const GrayImage img = RenderCameraImage(sc, cam, T_W_C, rc, 0);
  TagDetectorConfig tc;
  tc.decimate = 1.0;
  tc.refine_edges = true;
  std::unique_ptr<TagDetector> detector;
  ASSERT_TRUE(TagDetector::Create(tc, &detector).ok());
  std::vector<TagDetection> dets;
  ASSERT_TRUE(detector->Detect({img.width, img.height, img.width, img.data.data()}, &dets).ok());
  bool found = false;
  double worst = 0;
  for (const TagDetection& det : dets) {
    if (det.id != tag.id) continue;
    found = true;
    // Each detected corner against the nearest projected true corner. libapriltag puts
    // pixel centres at +0.5 (corner of pixel (0,0) at 0), our model at integers.
    for (int k = 0; k < 4; ++k) {
      double best = 1e9;
      for (const Eigen::Vector3d& X : sc.TagCorners(0)) {
        Eigen::Vector2d uv;
        ASSERT_TRUE(cam.Project(T_W_C.Inverse() * X, &uv));
        best = std::min(best, (uv - (det.corners[k] - Eigen::Vector2d::Constant(kOffset))).norm());
      }
      worst = std::max(worst, best);
    }
  }
  std::printf("tag %d detected: %d, worst corner error %.3f px\n", tag.id, found, worst);
  ASSERT_TRUE(found);
  EXPECT_LT(worst, 0.5);
}

TEST(Simulate, DeterministicDatasetThatReadsBack) {
  Rig rig;
  ASSERT_TRUE(LoadRig(BuiltinRigDir("penstock-quad"), &rig).ok());
  SimulationConfig cfg;
  cfg.camera_scale = 0.05;
  cfg.camera_rate = 2;
  cfg.lidar.azimuth_step_deg = 2.0;
  std::vector<std::string> dirs;
  for (int run = 0; run < 2; ++run) {
    const std::string dir = test::TempDir("sim" + std::to_string(run));
    std::filesystem::remove_all(dir);
    std::unique_ptr<DatasetWriter> w;
    ASSERT_TRUE(DatasetWriter::Create(dir, "t", "t", {"imu0", "lidar0", "cam0"}, &w).ok());
    SimulationReport rep;
    const Status st = Simulate(cfg, rig, 19.0, 42, w.get(), nullptr, &rep);
    ASSERT_TRUE(st.ok()) << st.message();
    EXPECT_EQ(rep.imu_samples, 19u * 200 + 1);
    EXPECT_EQ(rep.scans, 190u);
    dirs.push_back(dir);
  }
  Dataset d;
  ASSERT_TRUE(OpenDataset(dirs[0], &d).ok());
  EXPECT_EQ(d.imu.size(), 3801u);
  EXPECT_EQ(d.groundtruth.size(), 3801u);
  EXPECT_EQ(d.lidar_scans.size(), 190u);
  ASSERT_EQ(d.cameras.size(), 4u);
  EXPECT_EQ(d.camera_frames[0].size(), 39u);
  EXPECT_TRUE(d.cameras[0].model.has_mask() || !d.cameras[0].mask_path.empty());
  EXPECT_TRUE(std::filesystem::exists(dirs[0] + "/groundtruth/tags.yaml"));
  // Same seed, same bytes.
  for (const char* f : {"/mav0/imu0/data.csv", "/mav0/state_groundtruth_estimate0/data.csv",
                        "/groundtruth/map.yaml", "/mav0/lidar0/data/1500000000.pcd",
                        "/mav0/cam2/data/1500000000.png"}) {
    auto read = [](const std::string& p) {
      std::ifstream i(p, std::ios::binary);
      return std::string((std::istreambuf_iterator<char>(i)), std::istreambuf_iterator<char>());
    };
    const std::string a = read(dirs[0] + f), b = read(dirs[1] + f);
    EXPECT_FALSE(a.empty()) << f;
    EXPECT_EQ(a, b) << f;
  }
  for (const auto& d2 : dirs) std::filesystem::remove_all(d2);
}

}  // namespace
}  // namespace tunnelsam

namespace tunnelsam {
namespace {

// Culling by arc length and warm starts must not change what a ray hits.
TEST(Scene, HintedIntersectionEqualsFullSearch) {
  const Scene sc = BuildScene("center-hill");
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> u(-1, 1);
  int obstacles = 0, tags = 0;
  for (int i = 0; i < 20000; ++i) {
    const double s = 8 + 30 * (0.5 + 0.5 * u(rng));
    const Eigen::Vector3d o = sc.spine().FromLocal(s, 0.8 * u(rng), 0.8 * u(rng));
    const Eigen::Vector3d d = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
    const auto full = sc.Intersect(o, d, 60.0);
    RayHint h;
    h.u_origin = sc.spine().ClosestPoint(o).u;
    h.s_origin = sc.spine().ArcLength(*h.u_origin);
    const auto fast = sc.Intersect(o, d, 60.0, h);
    ASSERT_EQ(full.has_value(), fast.has_value());
    if (!full) continue;
    EXPECT_NEAR(full->range, fast->range, 1e-9);
    EXPECT_EQ(full->material, fast->material);
    obstacles += full->material == Material::kPerson || full->material == Material::kScaffold;
    tags += full->material == Material::kTag;
  }
  EXPECT_GT(obstacles, 10);
  EXPECT_GT(tags, 5);
}

TEST(LidarSimulator, PlanarScannerSweeps270Degrees) {
  const Scene sc = BuildScene("center-hill");
  const auto traj = Flight(sc, 30);
  Rig rig;
  ASSERT_TRUE(LoadRig(BuiltinRigDir("penstock-quad"), &rig).ok());
  ASSERT_EQ(rig.planar_lidars.size(), 2u);
  LidarSimConfig cfg;
  cfg.noise_scale = 0;
  cfg.azimuth_step_deg = 0.25;
  for (const LidarCalibration& cal : rig.planar_lidars) {
    LidarScanStats st;
    const LidarScan scan = SimulateLidarScan(sc, *traj, cal, cfg, 9.0, 0, 1, &st);
    EXPECT_EQ(st.fired, 1081u);  // 270° / 0.25° + 1
    const Pose T_B_L = cal.T_lidar_imu.Inverse();
    for (const LidarPoint& p : scan.points) {
      EXPECT_EQ(p.ring, 0);
      EXPECT_NEAR(p.p.z(), 0, 1e-6);  // in the scan plane
      const Eigen::Vector3d q = (traj->At(9.0 + p.t).T_W_B * T_B_L) * p.p.cast<double>();
      EXPECT_LT(SurfaceDistance(sc, q), 1e-5);
    }
    EXPECT_GT(scan.points.size(), 900u);
  }
}

}  // namespace
}  // namespace tunnelsam

namespace tunnelsam {
namespace {

// Pixels outside the lens' valid field of view (the far corners of this fisheye) and masked
// pixels stay black: no light, no noise.
TEST(CameraRenderer, InvalidAndMaskedPixelsStayBlack) {
  const Scene sc = BuildScene("straight");
  CameraModel cam;
  ASSERT_TRUE(CameraModel::Create(DistortionModel::kEquidistant, Eigen::Vector4d(47, 47, 64, 51.2),
                                  {-0.013211, -0.00988947, 0.0121051, -0.00452971}, 128, 102, &cam)
                  .ok());
  Eigen::Vector3d ray;
  ASSERT_FALSE(cam.Unproject(Eigen::Vector2d(0, 0), &ray));
  std::vector<uint8_t> mask(128 * 102, 255);
  mask[51 * 128 + 64] = 0;
  ASSERT_TRUE(cam.SetMask(128, 102, mask).ok());
  const Pose T_W_C(Eigen::Matrix3d(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY())),
                   sc.spine().Position(10.0));
  CameraRenderConfig rc;
  rc.noise_sigma = 20;
  const GrayImage img = RenderCameraImage(sc, cam, T_W_C, rc, 0);
  EXPECT_EQ(img.at(0, 0), 0);
  EXPECT_EQ(img.at(127, 101), 0);
  EXPECT_EQ(img.at(64, 51), 0);
  EXPECT_GT(img.at(64, 40), 0);
}

}  // namespace
}  // namespace tunnelsam

namespace tunnelsam {
namespace {

// The tag detector's contrast threshold (TagDetectorConfig::min_white_black_diff, 25 by
// default; libapriltag's own default is 5) on rendered tunnel views: the rig's four cameras at
// the benchmark's 640 x 512 (camera scale 0.5) along a 30 s flight under the ceiling tag line,
// with the renderer's default noise and lighting. The views are the hardest: those whose
// largest whole tag is the smallest (170-320 px^2: far, dim; smaller ones are not detected at
// all here), each clear and in light mist (0.3). The default must find every detection the
// permissive threshold finds, with the same corners, and the weakest detection must survive
// twice the default: measured, the first detection is lost at 70 here (at 50 on the long
// rendered flight of bench/tunnel_tags_bench.sh), so a default of 40 fails this test.
TEST(CameraRenderer, DefaultTagContrastThresholdKeepsEveryRenderedTag) {
  const Scene sc = BuildScene("center-hill");
  const auto traj = Flight(sc, 30);
  Rig rig;
  ASSERT_TRUE(LoadRig(BuiltinRigDir("penstock-quad"), &rig).ok());
  struct View {
    double t;
    int cam;
    double area;  // of the largest whole tag in view [px^2]
  };
  std::vector<CameraModel> cams(rig.cameras.size());
  std::vector<View> views;
  for (size_t c = 0; c < rig.cameras.size(); ++c) {
    ASSERT_TRUE(rig.cameras[c].model.Scaled(0.5, &cams[c]).ok());
  }
  for (double t = 2.0; t < 28.0; t += 0.25) {
    for (size_t c = 0; c < cams.size(); ++c) {
      const Pose T_C_W = (traj->At(t).T_W_B * rig.cameras[c].T_cam_imu->Inverse()).Inverse();
      double largest = 0;
      for (size_t i = 0; i < sc.tags().size(); ++i) {
        std::array<Eigen::Vector2d, 4> uv;
        bool whole = true;
        int k = 0;
        for (const Eigen::Vector3d& X : sc.TagCorners(i)) {
          const Eigen::Vector3d p = T_C_W * X;
          whole = whole && p.z() > 0 && cams[c].Project(p, &uv[k]) && uv[k].x() > 2 &&
                  uv[k].y() > 2 && uv[k].x() < cams[c].width() - 3 &&
                  uv[k].y() < cams[c].height() - 3;
          ++k;
        }
        if (!whole) continue;
        double a = 0;  // shoelace
        for (int j = 0; j < 4; ++j) {
          a += uv[j].x() * uv[(j + 1) % 4].y() - uv[(j + 1) % 4].x() * uv[j].y();
        }
        largest = std::max(largest, 0.5 * std::abs(a));
      }
      if (largest >= 170 && largest <= 320) views.push_back({t, static_cast<int>(c), largest});
    }
  }
  ASSERT_GE(views.size(), 6u);
  std::sort(views.begin(), views.end(),
            [](const View& a, const View& b) { return a.area < b.area; });
  auto detector = [](int threshold) {
    TagDetectorConfig c;
    c.min_white_black_diff = threshold;
    std::unique_ptr<TagDetector> d;
    EXPECT_TRUE(TagDetector::Create(c, &d).ok());
    return d;
  };
  const int dflt = TagDetectorConfig().min_white_black_diff;
  const auto loose = detector(5), ours = detector(dflt);
  CameraRenderConfig rc;
  // Smallest tags first; views where nothing is found (a tag behind the rig's mask, too
  // oblique) are skipped; each view with detections again in mist. At most 12 renders
  // (~0.7 s each).
  int renders = 0, with_tags = 0, weakest = 1000;
  for (size_t k = 0; k < views.size() && renders < 12 && with_tags < 4; ++k) {
    const View& v = views[k];
    const Pose T_W_C = traj->At(v.t).T_W_B * rig.cameras[v.cam].T_cam_imu->Inverse();
    for (const double mist : {0.0, 0.3}) {
      const GrayImage img = RenderCameraImage(sc, cams[v.cam], T_W_C, rc, k, mist);
      ++renders;
      const GreyImageView view{img.width, img.height, img.width, img.data.data()};
      std::vector<TagDetection> a, b;
      ASSERT_TRUE(loose->Detect(view, &a).ok());
      if (a.empty()) break;
      with_tags += mist == 0;
      ASSERT_TRUE(ours->Detect(view, &b).ok());
      ASSERT_EQ(b.size(), a.size()) << "t " << v.t << " camera " << v.cam << " mist " << mist;
      for (size_t i = 0; i < a.size(); ++i) {
        EXPECT_EQ(b[i].id, a[i].id);
        for (int c = 0; c < 4; ++c) EXPECT_LE((b[i].corners[c] - a[i].corners[c]).norm(), 1e-9);
      }
      // Raise the threshold in steps of 10 until one of the view's detections is lost.
      int lost = 0;
      for (int th = 10; th <= 150 && !lost; th += 10) {
        std::vector<TagDetection> c;
        ASSERT_TRUE(detector(th)->Detect(view, &c).ok());
        if (c.size() < a.size()) lost = th;
      }
      if (lost) weakest = std::min(weakest, lost);
      std::printf(
          "t %.2f s camera %d%s (largest tag %.0f px^2): %zu detections, the first lost "
          "at threshold %d\n",
          v.t, v.cam, mist > 0 ? " in mist" : "", v.area, a.size(), lost);
    }
  }
  EXPECT_GE(with_tags, 3);  // the views do show tags
  // A margin of 2 in contrast against the weakest rendered tag.
  std::printf("default threshold %d; weakest detection lost at %d\n", dflt, weakest);
  EXPECT_GE(weakest, 2 * dflt);
}

}  // namespace
}  // namespace tunnelsam

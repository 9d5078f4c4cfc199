// `tunnelsam demo`: the README's main job until the simulator and estimator exist. It builds
// the embedded default scene (a small center-hill-like penstock: level section, bend, 30°
// incline), writes the map (YAML, PLY mesh), flies a camera along it, renders fisheye
// frames by ray casting, writes everything as a dataset, reads the dataset back, and checks
// the ground-truth poses against the map's local frames (s, y, z, roll, pitch, yaw).
#include <spdlog/spdlog.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>

#include "apps/commands.h"
#include "apps/config_yaml.h"
#include "core/common/progress.h"
#include "core/io/dataset.h"
#include "core/io/map_io.h"
#include "datasets/analytic_spine.h"
#include "datasets/tunnel_renderer.h"

namespace tunnelsam::app {
namespace {

struct DemoOptions {
  std::string out = "tunnelsam_demo";
  int frames = 12;
  double scale = 0.25;  // camera resolution relative to the penstock rig's 1280x1024
  double radius = 1.5;  // tunnel radius [m]
};

int RunDemo(const DemoOptions& o, const GlobalOptions& g) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::create_directories(o.out, ec);
  if (ec) {
    spdlog::error("{}: cannot create output folder ({})", o.out, ec.message());
    return 2;
  }
  {
    std::ofstream cfg(o.out + "/config.yaml");
    cfg << ConfigToYaml(g.config);
  }
  // 1. Scene: level 12 m, 30° bend of radius 8 m, 12 m incline.
  AnalyticSpine spine(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX());
  spine.AddStraight(12.0);
  spine.AddArc(30.0 * M_PI / 180, 8.0, -Eigen::Vector3d::UnitY());
  spine.AddStraight(12.0);
  KnotChain chain(g.config.map);
  if (Status st = spine.ToKnotChain(
          g.config.map, [&](double) { return o.radius; }, &chain);
      !st.ok()) {
    spdlog::error("{}", st.message());
    return 2;
  }
  const MapFile map = MapFromChain(chain);
  if (Status st = WriteMapYaml(o.out + "/map.yaml", map); !st.ok())
    return spdlog::error("{}", st.message()), 2;
  if (Status st = WriteMeshPly(o.out + "/map.ply", chain.Mesh(0.1, 48)); !st.ok()) {
    return spdlog::error("{}", st.message()), 2;
  }
  spdlog::info("map: {} knots over {:.2f} m (spline vs analytic spine checked below)", chain.size(),
               chain.length());

  // 2. Camera modelled on the penstock rig's fisheye (equidistant, fx ~ 470 at 1280x1024).
  const int w = std::max(16, static_cast<int>(1280 * o.scale));
  const int h = std::max(16, static_cast<int>(1024 * o.scale));
  const double k = w / 1280.0;
  CameraCalibration cam;
  cam.name = "cam0";
  if (Status st = CameraModel::Create(
          DistortionModel::kEquidistant,
          Eigen::Vector4d(470.338 * k, 470.521 * k, 639.698 * k, 524.42 * k * h / (1024 * k)),
          {-0.013211, -0.00988947, 0.0121051, -0.00452971}, w, h, &cam.model);
      !st.ok()) {
    return spdlog::error("{}", st.message()), 2;
  }
  // Body (IMU) x forward, y left, z up; camera z forward, x right, y down.
  Eigen::Matrix3d R_B_C;
  R_B_C.col(0) = -Eigen::Vector3d::UnitY();
  R_B_C.col(1) = -Eigen::Vector3d::UnitZ();
  R_B_C.col(2) = Eigen::Vector3d::UnitX();
  const Pose T_B_C(R_B_C, Eigen::Vector3d(0.1, 0, 0.05));
  cam.T_cam_imu = T_B_C.Inverse();

  // 3. Dataset with ground truth and rendered frames.
  const std::string ds_root = o.out + "/dataset";
  fs::remove_all(ds_root, ec);
  std::unique_ptr<DatasetWriter> writer;
  if (Status st = DatasetWriter::Create(ds_root, "demo-penstock",
                                        "tunnelsam demo: embedded small center-hill-like scene",
                                        {"cam0"}, &writer);
      !st.ok()) {
    return spdlog::error("{}", st.message()), 2;
  }
  writer->WriteCameraChain({cam});
  writer->WriteGroundTruthMap(map);
  TunnelRenderConfig render;
  struct Truth {
    double s, y, z;
    Eigen::Vector3d rpy;
  };
  std::vector<Truth> truth;
  ProgressBar bar("rendering", o.frames);
  const double s0 = 2.0, s1 = chain.length() - 4.0;
  for (int i = 0; i < o.frames; ++i) {
    const double f = o.frames > 1 ? double(i) / (o.frames - 1) : 0.0;
    Truth t{s0 + f * (s1 - s0), 0.25 * std::sin(3 * f), -0.3 + 0.1 * std::cos(5 * f),
            Eigen::Vector3d(0.03 * std::sin(7 * f), 0.05 * std::cos(4 * f), 0.1 * std::sin(2 * f))};
    truth.push_back(t);
    GroundTruthState gt;
    gt.t_ns = 1'000'000'000LL + static_cast<int64_t>(i) * 50'000'000LL;
    gt.T_W_B = Pose(chain.FromLocalAttitude(t.s, t.rpy), chain.FromLocal(t.s, t.y, t.z));
    writer->AddGroundTruth(gt);
    const GrayImage img = RenderTunnelImage(chain, cam.model, gt.T_W_B * T_B_C, render, i);
    if (Status st = writer->AddImage(0, gt.t_ns, img); !st.ok()) {
      return spdlog::error("{}", st.message()), 2;
    }
    if (i == 0 || i == o.frames / 2) {
      WriteGrayImage(o.out + "/frame_" + std::to_string(i) + ".png", img);
    }
    bar.Update(i + 1);
  }
  bar.Finish();
  if (Status st = writer->Close(); !st.ok()) return spdlog::error("{}", st.message()), 2;

  // 4. Read it back and check poses against the map's local frames.
  Dataset d;
  if (Status st = OpenDataset(ds_root, &d); !st.ok()) return spdlog::error("{}", st.message()), 2;
  KnotChain chain2;
  if (Status st = ChainFromMap(*d.groundtruth_map, g.config.map, &chain2); !st.ok()) {
    return spdlog::error("{}", st.message()), 2;
  }
  double max_pos = 0, max_att = 0, max_spine = 0;
  for (double s = 0; s <= spine.length(); s += 0.05) {
    const auto c = chain2.ClosestPoint(spine.Position(s));
    if (!c.beyond_end) max_spine = std::max(max_spine, c.distance);  // past the last knot: unmapped
  }
  std::printf("\n  frame       s [m]    y [m]    z [m]  roll[deg] pitch[deg] yaw[deg]\n");
  for (size_t i = 0; i < d.groundtruth.size(); ++i) {
    const Pose& T = d.groundtruth[i].T_W_B;
    ClosestPointQuery q;
    q.u_hint = chain2.ParameterAtArcLength(truth[i].s);
    const LocalPosition l = chain2.ToLocal(T.p, q);
    const Eigen::Vector3d rpy = chain2.LocalAttitude(l.s, T.R());
    std::printf("  %5zu  %10.3f %8.3f %8.3f %9.3f %9.3f %9.3f\n", i, l.s, l.y, l.z,
                rpy.x() * 180 / M_PI, rpy.y() * 180 / M_PI, rpy.z() * 180 / M_PI);
    max_pos = std::max({max_pos, std::abs(l.s - truth[i].s), std::abs(l.y - truth[i].y),
                        std::abs(l.z - truth[i].z)});
    max_att = std::max(max_att, (rpy - truth[i].rpy).cwiseAbs().maxCoeff());
  }
  std::printf("\n  %zu knots, tunnel length %.2f m, radius %.2f m\n", chain2.size(),
              chain2.length(), o.radius);
  std::printf("  Bezier spine vs analytic spine: max distance %.2e m\n", max_spine);
  std::printf("  local-frame round trip over %zu poses: position %.2e m, attitude %.2e rad\n",
              d.groundtruth.size(), max_pos, max_att);
  std::printf("  wrote %s/{map.yaml,map.ply,frame_*.png,config.yaml} and dataset %s\n",
              o.out.c_str(), ds_root.c_str());
  const bool ok = max_spine < 1e-3 && max_pos < 1e-6 && max_att < 1e-6;
  std::printf("  demo %s\n", ok ? "OK" : "FAILED (round trip or spline error too large)");
  return ok ? 0 : 1;
}

}  // namespace

void RegisterDemo(CLI::App& app, GlobalOptions& g) {
  auto* cmd = app.add_subcommand(
      "demo", "Embedded default scene: map, rendered fisheye frames, dataset round trip");
  auto o = std::make_shared<DemoOptions>();
  cmd->add_option("--out", o->out, "output folder")->capture_default_str();
  cmd->add_option("--frames", o->frames, "frames to render")
      ->capture_default_str()
      ->check(CLI::Range(1, 10000));
  cmd->add_option("--scale", o->scale, "camera resolution scale (1 = 1280x1024)")
      ->capture_default_str()
      ->check(CLI::Range(0.01, 2.0));
  cmd->add_option("--radius", o->radius, "tunnel radius [m]")
      ->capture_default_str()
      ->check(CLI::Range(0.2, 20.0));
  cmd->callback([&g, o] { g.exit_code = RunDemo(*o, g); });
}

}  // namespace tunnelsam::app

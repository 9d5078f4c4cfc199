// `tunnelsam simulate`: a synthetic penstock flight with ground truth, as a dataset.
#include <spdlog/spdlog.h>
#include <sys/resource.h>

#include <chrono>
#include <filesystem>
#include <fstream>

#include "apps/commands.h"
#include "apps/config_yaml.h"
#include "core/common/progress.h"
#include "core/io/map_io.h"
#include "datasets/simulator.h"

namespace tunnelsam::app {
namespace {

struct SimulateOptions {
  std::string preset = "center-hill";
  double duration = 60;
  uint64_t seed = 1;
  std::string out;
  std::string rig = "penstock-quad";
  bool no_imu = false, no_lidar = false, planar_lidars = false;
  int cameras = -1;
  double noise_scale = -1, camera_scale = -1, camera_rate = -1;
  bool force = false;
};

double PeakMemoryMiB() {
  rusage u;
  getrusage(RUSAGE_SELF, &u);
  return u.ru_maxrss / 1024.0;
}

// 2 x 2 (or 1 x N) tile of the first frames written at mid-flight, for a quick look.
void WritePreview(const std::string& out, const Dataset& d) {
  if (d.cameras.empty()) return;
  std::filesystem::create_directories(out + "/preview");
  const size_t n = d.cameras.size();
  const int cols = n >= 4 ? 2 : static_cast<int>(n), rows = static_cast<int>((n + cols - 1) / cols);
  GrayImage tile;
  std::vector<GrayImage> imgs(n);
  for (size_t c = 0; c < n; ++c) {
    if (d.camera_frames[c].empty() ||
        !d.LoadCameraImage(c, d.camera_frames[c].size() / 2, &imgs[c]).ok()) {
      return;
    }
  }
  const int w = imgs[0].width, h = imgs[0].height;
  tile.width = cols * w;
  tile.height = rows * h;
  tile.data.assign(static_cast<size_t>(tile.width) * tile.height, 0);
  for (size_t c = 0; c < n; ++c) {
    const int ox = (c % cols) * w, oy = (c / cols) * h;
    for (int y = 0; y < std::min(h, imgs[c].height); ++y) {
      for (int x = 0; x < std::min(w, imgs[c].width); ++x) {
        tile.data[static_cast<size_t>(oy + y) * tile.width + ox + x] = imgs[c].at(x, y);
      }
    }
  }
  WriteGrayImage(out + "/preview/cameras.png", tile);
}

int RunSimulate(const SimulateOptions& o, const GlobalOptions& g) {
  Config cfg = g.config;
  // The preset sets the scene; a --config file's sim.scene keys then override it.
  if (Status st = SceneConfig::FromPreset(o.preset, &cfg.sim.scene); !st.ok()) {
    spdlog::error("{}", st.message());
    return 2;
  }
  if (!g.config_path.empty()) {
    if (Status st = LoadConfig(g.config_path, &cfg); !st.ok())
      return spdlog::error("{}", st.message()), 2;
  }
  if (o.no_imu) cfg.sim.imu_enabled = false;
  if (o.no_lidar) cfg.sim.lidar_enabled = false;
  if (o.planar_lidars) cfg.sim.planar_lidars = true;
  if (o.cameras >= 0) cfg.sim.num_cameras = o.cameras;
  if (o.noise_scale >= 0) cfg.sim.noise_scale = o.noise_scale;
  if (o.camera_scale > 0) cfg.sim.camera_scale = o.camera_scale;
  if (o.camera_rate > 0) cfg.sim.camera_rate = o.camera_rate;
  std::string why;
  if (!cfg.IsValid(&why)) return spdlog::error("invalid configuration: {}", why), 2;

  const std::string rig_dir = std::filesystem::is_directory(o.rig) ? o.rig : BuiltinRigDir(o.rig);
  if (rig_dir.empty()) {
    spdlog::error("--rig {}: neither a folder nor a built-in rig (built-in: penstock-quad)", o.rig);
    return 2;
  }
  Rig rig;
  if (Status st = LoadRig(rig_dir, &rig); !st.ok()) return spdlog::error("{}", st.message()), 2;
  if (o.force) std::filesystem::remove_all(o.out);
  std::unique_ptr<DatasetWriter> writer;
  std::vector<std::string> sensors;
  if (cfg.sim.imu_enabled) sensors.push_back("imu0");
  if (cfg.sim.lidar_enabled) sensors.push_back("lidar0");
  if (cfg.sim.planar_lidars) {
    for (size_t k = 0; k < rig.planar_lidars.size(); ++k)
      sensors.push_back("lidar" + std::to_string(k + 1));
  }
  for (int c = 0; c < std::min<int>(cfg.sim.num_cameras, rig.cameras.size()); ++c) {
    sensors.push_back("cam" + std::to_string(c));
  }
  if (Status st = DatasetWriter::Create(o.out, "sim-" + o.preset,
                                        "tunnelsam simulate --preset " + o.preset + " --duration " +
                                            std::to_string(o.duration) + " --seed " +
                                            std::to_string(o.seed),
                                        sensors, &writer);
      !st.ok()) {
    return spdlog::error("{} (use --force to overwrite)", st.message()), 2;
  }
  {
    std::ofstream f(o.out + "/simulation.yaml");
    f << "# effective configuration of this simulation (re-run with --config)\n"
      << "# preset: " << o.preset << ", duration: " << o.duration << " s, seed: " << o.seed
      << ", rig: " << rig_dir << "\n"
      << ConfigToYaml(cfg);
  }
  spdlog::info("simulating {} s of '{}' (seed {}) into {}", o.duration, o.preset, o.seed, o.out);
  ProgressBar bar("simulate", 1000);
  SimulationReport rep;
  const auto t0 = std::chrono::steady_clock::now();
  const Status st = Simulate(
      cfg.sim, rig, o.duration, o.seed, writer.get(),
      [&](double f) { bar.Update(static_cast<size_t>(f * 1000)); }, &rep);
  bar.Finish();
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!st.ok()) {
    spdlog::error("{}", st.message());
    spdlog::error("what was written so far stays in {}", o.out);
    return 2;
  }
  Dataset d;
  if (Status rs = OpenDataset(o.out, &d); !rs.ok()) {
    spdlog::error("the written dataset does not read back: {}", rs.message());
    return 2;
  }
  KnotChain chain;
  if (ChainFromMap(*d.groundtruth_map, cfg.map, &chain).ok()) {
    WriteMeshPly(o.out + "/groundtruth/map.ply", chain.Mesh(0.1, 48));
  }
  WritePreview(o.out, d);
  std::printf("\nsimulated %s: %.1f s flight, %zu knots (%.1f m of tunnel), %zu tags\n",
              o.preset.c_str(), o.duration, rep.knots, chain.length(), rep.tags);
  std::printf(
      "  flight: take-off at s=%.1f m, turn at s=%.1f m%s, peak speed %.2f m/s, hover %.1f s\n",
      rep.flight.s_start, rep.flight.s_turn, rep.flight.reaches_gate ? " (gate)" : "",
      rep.flight.peak_speed, rep.flight.hover_time);
  std::printf("  imu0   %7zu samples        %6.2f s\n", rep.imu_samples, rep.seconds_imu);
  std::printf(
      "  lidar0 %7zu scans, %zu points (%.1f %% returned, %zu dropped, %zu multipath)  %6.2f s\n",
      rep.scans, rep.points, rep.lidar.fired ? 100.0 * rep.lidar.returned / rep.lidar.fired : 0.0,
      rep.lidar.dropped, rep.lidar.multipath, rep.seconds_lidar);
  if (rep.planar_scans) {
    std::printf("  planar %7zu scans, %zu points   %6.2f s\n", rep.planar_scans, rep.planar_points,
                rep.seconds_planar);
  }
  std::printf("  cams   %7zu images (%dx%d)   %6.2f s\n", rep.images,
              d.cameras.empty() ? 0 : d.cameras[0].model.width(),
              d.cameras.empty() ? 0 : d.cameras[0].model.height(), rep.seconds_cameras);
  std::printf("  total wall time %.2f s, peak memory %.0f MiB\n", wall, PeakMemoryMiB());
  std::printf(
      "  wrote %s (dataset), %s/groundtruth/{map.yaml,map.ply,tags.yaml}, %s/preview/cameras.png\n",
      o.out.c_str(), o.out.c_str(), o.out.c_str());
  return 0;
}

}  // namespace

void RegisterSimulate(CLI::App& app, GlobalOptions& g) {
  auto* cmd = app.add_subcommand(
      "simulate", "Synthetic penstock flight with ground truth, written as a dataset");
  auto o = std::make_shared<SimulateOptions>();
  cmd->add_option("--preset", o->preset, "center-hill | glen-canyon | corridor | straight")
      ->capture_default_str();
  cmd->add_option("--duration", o->duration, "flight duration [s]")
      ->capture_default_str()
      ->check(CLI::Range(5.0, 3600.0));
  cmd->add_option("--seed", o->seed, "random seed (same seed, same dataset)")
      ->capture_default_str();
  cmd->add_option("--out", o->out, "output dataset folder")->required();
  cmd->add_option("--rig", o->rig,
                  "rig folder (imu.yaml, lidar.yaml, camchain.yaml) or built-in name")
      ->capture_default_str();
  cmd->add_flag("--no-imu", o->no_imu, "do not write the IMU");
  cmd->add_flag("--no-lidar", o->no_lidar, "do not write the lidar");
  cmd->add_flag("--planar-lidars", o->planar_lidars, "also write the rig's planar (2D) lidars");
  cmd->add_option("--cameras", o->cameras, "number of cameras to render (0 = none)")
      ->check(CLI::Range(0, 16));
  cmd->add_option("--noise-scale", o->noise_scale, "multiplies all sensor noise (0 = exact)")
      ->check(CLI::Range(0.0, 100.0));
  cmd->add_option("--camera-scale", o->camera_scale, "camera resolution scale")
      ->check(CLI::Range(0.02, 2.0));
  cmd->add_option("--camera-rate", o->camera_rate, "camera rate [Hz]")
      ->check(CLI::Range(0.1, 200.0));
  cmd->add_flag("--force", o->force, "overwrite an existing output folder");
  cmd->callback([&g, o] { g.exit_code = RunSimulate(*o, g); });
}

}  // namespace tunnelsam::app

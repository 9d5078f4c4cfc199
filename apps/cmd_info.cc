// `tunnelsam info <dataset>`: sensors present, durations, rates, gaps, calibration sanity.
#include <spdlog/spdlog.h>

#include <cmath>
#include <iostream>
#include <nlohmann/json.hpp>

#include "apps/commands.h"
#include "core/common/progress.h"
#include "core/io/dataset.h"

namespace tunnelsam::app {
namespace {

nlohmann::json StatsJson(const StreamStats& s) {
  nlohmann::json j;
  j["count"] = s.count;
  j["t_first_ns"] = s.t_first;
  j["t_last_ns"] = s.t_last;
  j["duration_s"] = s.duration_s;
  j["rate_hz"] = s.rate_hz;
  j["max_dt_s"] = s.max_dt_s;
  j["gaps"] = s.num_gaps;
  j["largest_gaps"] = nlohmann::json::array();
  for (auto& [t, g] : s.largest_gaps) j["largest_gaps"].push_back({{"after_ns", t}, {"gap_s", g}});
  return j;
}

std::vector<int64_t> Stamps(const std::vector<StampedFile>& f) {
  std::vector<int64_t> t;
  for (auto& x : f) t.push_back(x.t_ns);
  return t;
}

// Plausibility checks a person would do by eye; each finding is a warning string.
std::vector<std::string> CheckCalibration(const Dataset& d, const StreamStats* imu_stats,
                                          const StreamStats* lidar_stats) {
  std::vector<std::string> w;
  if (d.imu_calibration) {
    const ImuCalibration& c = *d.imu_calibration;
    if (c.accelerometer_noise_density > 1 || c.accelerometer_noise_density < 1e-5) {
      w.push_back("imu: accelerometer_noise_density " +
                  std::to_string(c.accelerometer_noise_density) +
                  " m/s^2/sqrt(Hz) is outside the plausible 1e-5..1");
    }
    if (c.gyroscope_noise_density > 0.1 || c.gyroscope_noise_density < 1e-6) {
      w.push_back("imu: gyroscope_noise_density " + std::to_string(c.gyroscope_noise_density) +
                  " rad/s/sqrt(Hz) is outside the plausible 1e-6..0.1");
    }
    if (imu_stats && imu_stats->rate_hz > 0 &&
        std::abs(imu_stats->rate_hz / c.update_rate - 1) > 0.05) {
      w.push_back("imu: data rate " + std::to_string(imu_stats->rate_hz) +
                  " Hz differs from calib update_rate " + std::to_string(c.update_rate) + " Hz");
    }
  }
  if (!d.imu.empty()) {
    // At rest or hovering the mean specific force is near g; far off means wrong units.
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const ImuSample& s : d.imu) mean += s.acc;
    mean /= d.imu.size();
    if (mean.norm() < 5 || mean.norm() > 15) {
      w.push_back("imu: mean |acc| " + std::to_string(mean.norm()) +
                  " m/s^2 is far from 9.81 (units g instead of m/s^2?)");
    }
  }
  if (d.lidar_calibration && lidar_stats && lidar_stats->rate_hz > 0 &&
      std::abs(lidar_stats->rate_hz / d.lidar_calibration->rate - 1) > 0.05) {
    w.push_back("lidar0: data rate " + std::to_string(lidar_stats->rate_hz) +
                " Hz differs from calib rate " + std::to_string(d.lidar_calibration->rate) + " Hz");
  }
  for (const CameraCalibration& c : d.cameras) {
    const double* k = c.model.intrinsics();
    if (k[2] < 0 || k[2] > c.model.width() || k[3] < 0 || k[3] > c.model.height()) {
      w.push_back(c.name + ": principal point outside the image");
    }
    if (std::abs(k[0] / k[1] - 1) > 0.1) w.push_back(c.name + ": fx/fy differ by more than 10 %");
    if (!c.T_cam_imu) w.push_back(c.name + ": no T_cam_imu (camera-IMU extrinsics unknown)");
  }
  return w;
}

// Reads every scan and image: unreadable files, empty scans, dropped NaN points.
nlohmann::json DeepCheck(const Dataset& d) {
  nlohmann::json j;
  size_t empty = 0, bad = 0, nonfinite = 0, points = 0;
  std::vector<std::string> errors;
  ProgressBar bar("checking scans", d.lidar_scans.size());
  for (size_t i = 0; i < d.lidar_scans.size(); ++i) {
    LidarScan scan;
    PcdReadReport rep;
    if (Status st = d.LoadLidarScan(i, &scan, &rep); !st.ok()) {
      ++bad;
      if (errors.size() < 5) errors.push_back(st.message());
    } else {
      empty += scan.points.empty();
      nonfinite += rep.non_finite;
      points += scan.points.size();
    }
    bar.Update(i + 1);
  }
  if (!d.lidar_scans.empty()) {
    bar.Finish();
    j["lidar0"] = {
        {"unreadable", bad},
        {"empty_scans", empty},
        {"non_finite_points", nonfinite},
        {"mean_points", d.lidar_scans.size() > bad ? points / (d.lidar_scans.size() - bad) : 0}};
  }
  for (size_t c = 0; c < d.cameras.size(); ++c) {
    size_t cbad = 0, wrong_size = 0;
    ProgressBar cbar("checking " + d.cameras[c].name, d.camera_frames[c].size());
    for (size_t i = 0; i < d.camera_frames[c].size(); ++i) {
      GrayImage img;
      if (Status st = d.LoadCameraImage(c, i, &img); !st.ok()) {
        ++cbad;
        if (errors.size() < 5) errors.push_back(st.message());
      } else if (img.width != d.cameras[c].model.width() ||
                 img.height != d.cameras[c].model.height()) {
        ++wrong_size;
      }
      cbar.Update(i + 1);
    }
    cbar.Finish();
    j[d.cameras[c].name] = {{"unreadable", cbad}, {"wrong_resolution", wrong_size}};
  }
  j["errors"] = errors;
  return j;
}

int RunInfo(const std::string& path, bool json_out, bool deep, const GlobalOptions& g) {
  Dataset d;
  if (Status st = OpenDataset(path, &d); !st.ok()) {
    spdlog::error("{}", st.message());
    return 2;
  }
  const double gf = g.config.info.gap_factor;
  const size_t keep = g.config.info.max_gaps_listed;
  nlohmann::json j;
  j["root"] = d.root;
  j["name"] = d.name;
  j["sensors"] = nlohmann::json::object();
  std::optional<StreamStats> imu_stats, lidar_stats;
  if (d.has_imu()) {
    std::vector<int64_t> t;
    for (auto& s : d.imu) t.push_back(s.t_ns);
    imu_stats = ComputeStreamStats("imu0", t, gf, keep);
    j["sensors"]["imu0"] = StatsJson(*imu_stats);
  }
  if (d.has_lidar()) {
    lidar_stats = ComputeStreamStats("lidar0", Stamps(d.lidar_scans), gf, keep);
    j["sensors"]["lidar0"] = StatsJson(*lidar_stats);
    j["sensors"]["lidar0"]["model"] = d.lidar_calibration->model;
  }
  for (size_t k = 0; k < d.extra_lidars.size(); ++k) {
    const std::string name = "lidar" + std::to_string(k + 1);
    j["sensors"][name] =
        StatsJson(ComputeStreamStats(name, Stamps(d.extra_lidars[k].scans), gf, keep));
    j["sensors"][name]["model"] = d.extra_lidars[k].calibration.model;
  }
  for (size_t c = 0; c < d.cameras.size(); ++c) {
    StreamStats s = ComputeStreamStats(d.cameras[c].name, Stamps(d.camera_frames[c]), gf, keep);
    auto cj = StatsJson(s);
    const CameraModel& m = d.cameras[c].model;
    cj["model"] = DistortionModelName(m.model());
    cj["resolution"] = {m.width(), m.height()};
    cj["max_angle_deg"] = m.max_angle() * 180 / M_PI;
    cj["mask"] = d.cameras[c].mask_path;
    j["sensors"][d.cameras[c].name] = cj;
  }
  if (!d.groundtruth.empty()) {
    std::vector<int64_t> t;
    for (auto& s : d.groundtruth) t.push_back(s.t_ns);
    j["groundtruth"] = StatsJson(ComputeStreamStats("groundtruth", t, gf, keep));
  }
  if (d.groundtruth_map) {
    j["groundtruth_map"] = {{"knots", d.groundtruth_map->knots.size()},
                            {"spacing", d.groundtruth_map->spacing}};
  }
  const auto checks =
      CheckCalibration(d, imu_stats ? &*imu_stats : nullptr, lidar_stats ? &*lidar_stats : nullptr);
  j["calibration_warnings"] = checks;
  if (deep) j["files"] = DeepCheck(d);
  j["warnings"] = d.warnings;
  if (json_out) {
    std::cout << j.dump(2) << std::endl;
    return 0;
  }
  std::cout << "dataset " << d.root << (d.name.empty() ? "" : " (" + d.name + ")") << "\n";
  if (j["sensors"].empty()) std::cout << "  no sensor data found\n";
  for (auto& [name, s] : j["sensors"].items()) {
    std::printf("  %-8s %7zu msgs  %8.2f s  %8.2f Hz  max dt %.4f s  gaps %zu", name.c_str(),
                s["count"].get<size_t>(), s["duration_s"].get<double>(), s["rate_hz"].get<double>(),
                s["max_dt_s"].get<double>(), s["gaps"].get<size_t>());
    if (s.contains("model")) std::printf("  [%s]", s["model"].get<std::string>().c_str());
    std::printf("\n");
    for (auto& gap : s["largest_gaps"]) {
      std::printf("           gap of %.4f s after t=%lld ns\n", gap["gap_s"].get<double>(),
                  static_cast<long long>(gap["after_ns"].get<int64_t>()));
    }
  }
  if (j.contains("groundtruth")) {
    std::printf("  ground truth: %zu states over %.2f s\n", j["groundtruth"]["count"].get<size_t>(),
                j["groundtruth"]["duration_s"].get<double>());
  }
  if (d.groundtruth_map) {
    std::printf("  ground-truth map: %zu knots, spacing %.3f m\n", d.groundtruth_map->knots.size(),
                d.groundtruth_map->spacing);
  }
  for (const auto& w : checks) std::cout << "  check: " << w << "\n";
  for (const auto& w : d.warnings) std::cout << "  warning: " << w << "\n";
  if (checks.empty()) std::cout << "  calibration sanity: ok\n";
  if (deep) std::cout << "  files: " << j["files"].dump() << "\n";
  return 0;
}

}  // namespace

void RegisterInfo(CLI::App& app, GlobalOptions& g) {
  auto* cmd = app.add_subcommand(
      "info", "Sensors, durations, rates, gaps and calibration sanity of a dataset");
  auto path = std::make_shared<std::string>();
  auto json = std::make_shared<bool>(false);
  auto deep = std::make_shared<bool>(false);
  cmd->add_option("dataset", *path, "dataset folder (DATASET_FORMAT.md layout)")->required();
  cmd->add_flag("--json", *json, "print JSON instead of text");
  cmd->add_flag("--deep", *deep, "also read every scan and image (unreadable, empty, NaN points)");
  cmd->callback([&g, path, json, deep] { g.exit_code = RunInfo(*path, *json, *deep, g); });
}

}  // namespace tunnelsam::app

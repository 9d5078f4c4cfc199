// `tunnelsam simulate`: a whole synthetic flight written as a dataset (DATASET_FORMAT.md),
// streamed to disk sensor by sensor (bounded memory), deterministic for a seed.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "core/io/calibration.h"
#include "core/io/dataset.h"
#include "core/io/image.h"
#include "datasets/camera_renderer.h"
#include "datasets/imu_simulator.h"
#include "datasets/lidar_simulator.h"
#include "datasets/scene.h"
#include "datasets/trajectory.h"

namespace tunnelsam {

struct SimulationConfig {
  SceneConfig scene;
  FlightConfig flight;
  ImuSimConfig imu;
  LidarSimConfig lidar;
  CameraRenderConfig render;
  bool imu_enabled = true;        // write imu0
  bool lidar_enabled = true;      // write lidar0
  bool planar_lidars = false;     // also write the rig's planar scanners (lidar1, lidar2, ...)
  double planar_step_deg = 0.25;  // their angular step [deg]
  int num_cameras = 4;            // cameras of the rig to render (0 = none)
  double camera_rate = 20.0;      // [Hz]
  double camera_scale = 0.125;    // resolution relative to the rig's calibration
  double noise_scale = 1.0;       // multiplies every sensor's noise (0 = exact sensors)
  double mist_per_minute = 1.0;   // dust/mist episodes per minute of flight
  double mist_duration = 3.0;     // [s]
  double mist_strength = 0.85;    // peak wash-out in [0, 1]
  int threads = 2;                // camera rendering threads

  bool IsValid(std::string* why) const;
  template <class V>
  void Visit(V& v) {
    v.Section("scene", scene);
    v.Section("flight", flight);
    v.Section("imu", imu);
    v.Section("lidar", lidar);
    v.Section("render", render);
    v("imu_enabled", imu_enabled, "write imu0");
    v("lidar_enabled", lidar_enabled, "write lidar0");
    v("planar_lidars", planar_lidars, "also write the rig's planar scanners (lidar1, ...)");
    v("planar_step_deg", planar_step_deg, "angular step of the planar scanners [deg]");
    v("num_cameras", num_cameras, "cameras of the rig to render (0 = none)");
    v("camera_rate", camera_rate, "camera frame rate [Hz]");
    v("camera_scale", camera_scale, "camera resolution relative to the rig calibration");
    v("noise_scale", noise_scale, "multiplies every sensor's noise (0 = exact sensors)");
    v("mist_per_minute", mist_per_minute, "dust/mist episodes per minute");
    v("mist_duration", mist_duration, "length of a mist episode [s]");
    v("mist_strength", mist_strength, "peak wash-out of a mist episode in [0, 1]");
    v("threads", threads, "camera rendering threads");
  }
};

// A sensor rig: a calibration folder in the dataset layout (imu.yaml, lidar.yaml,
// camchain.yaml with masks).
struct Rig {
  std::string dir;
  ImuCalibration imu;
  LidarCalibration lidar;                       // lidar0
  std::vector<LidarCalibration> planar_lidars;  // lidar1, lidar2, ... (rings = 1)
  std::vector<CameraCalibration> cameras;
  std::vector<GrayImage> masks;  // per camera, empty image if none
};
Status LoadRig(const std::string& dir, Rig* rig);
// Folder of a built-in rig by name (e.g. "penstock-quad"): installed share/ or the source
// tree; empty if not found.
std::string BuiltinRigDir(const std::string& name);

struct SimulationReport {
  FlightSummary flight;
  size_t imu_samples = 0, scans = 0, points = 0, images = 0, tags = 0, knots = 0;
  size_t planar_scans = 0, planar_points = 0;
  LidarScanStats lidar;
  double seconds_setup = 0, seconds_imu = 0, seconds_lidar = 0, seconds_cameras = 0;
  double seconds_planar = 0;
};

// Simulates `duration` seconds into `writer` (already created). progress(fraction) is
// called as the flight advances.
Status Simulate(const SimulationConfig& config, const Rig& rig, double duration, uint64_t seed,
                DatasetWriter* writer, const std::function<void(double)>& progress,
                SimulationReport* report);

// Mist intensity in [0, 1] at time t for the episodes of (config, duration, seed).
double MistAt(const SimulationConfig& config, double duration, uint64_t seed, double t);

}  // namespace tunnelsam

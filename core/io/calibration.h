// Kalibr-style calibration files of a dataset (DATASET_FORMAT.md): calib/imu.yaml,
// calib/camchain.yaml, calib/lidar.yaml. Readers validate values and report file:line;
// keys they do not know are reported as warnings (Kalibr and TagSLAM add their own).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "core/camera/camera_model.h"
#include "core/common/status.h"
#include "core/geometry/se3.h"

namespace tunnelsam {

struct ImuCalibration {
  double accelerometer_noise_density = 0;  // sigma_a [m/s^2/sqrt(Hz)]
  double accelerometer_random_walk = 0;    // sigma_ba [m/s^3/sqrt(Hz)]
  double gyroscope_noise_density = 0;      // sigma_g [rad/s/sqrt(Hz)]
  double gyroscope_random_walk = 0;        // sigma_bg [rad/s^2/sqrt(Hz)]
  double update_rate = 200;                // [Hz]
  std::string rostopic;
};

struct CameraCalibration {
  std::string name;  // cam0, cam1, ...
  CameraModel model;
  std::optional<Pose> T_cam_imu;  // maps IMU coordinates into the camera frame
  std::string mask_path;          // absolute path of the mask PNG, or empty
  double timeshift_cam_imu = 0;   // [s]
};

struct LidarCalibration {
  std::string name = "lidar0";
  std::string model = "VLP-16";
  Pose T_lidar_imu;
  double range_noise_sigma = 0.03;             // [m]
  Eigen::Vector2d angular_noise_sigmas{0, 0};  // azimuth, elevation [rad]
  double min_range = 0.5, max_range = 100;     // [m]
  int rings = 16;                              // 1 = planar scanner (270 deg sweep)
  double rate = 10;                            // [Hz]
};

// `warnings` (optional) receives "file:line: unknown key 'k'" messages.
Status ReadImuCalibration(const std::string& path, ImuCalibration* out,
                          std::vector<std::string>* warnings = nullptr);
Status ReadCameraChain(const std::string& path, std::vector<CameraCalibration>* out,
                       std::vector<std::string>* warnings = nullptr);
// `name` selects the entry (lidar0, lidar1, ...). ReadLidarCalibrations reads them all.
Status ReadLidarCalibration(const std::string& path, LidarCalibration* out,
                            std::vector<std::string>* warnings = nullptr,
                            const std::string& name = "lidar0");
Status ReadLidarCalibrations(const std::string& path, std::vector<LidarCalibration>* out,
                             std::vector<std::string>* warnings = nullptr);

Status WriteImuCalibration(const std::string& path, const ImuCalibration& c);
// Writes mask paths relative to the camchain's folder when they lie below it.
Status WriteCameraChain(const std::string& path, const std::vector<CameraCalibration>& cams);
Status WriteLidarCalibration(const std::string& path, const LidarCalibration& c);
Status WriteLidarCalibrations(const std::string& path, const std::vector<LidarCalibration>& cs);

// Rotation part orthonormal (|R^T R - I| < tol, det = +1) and finite.
Status CheckRigidTransform(const Eigen::Matrix4d& T, double tol = 1e-6);

}  // namespace tunnelsam

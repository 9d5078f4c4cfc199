// Lidar scans: PCD through PCL with fields x y z intensity ring t (t = seconds since scan
// start). PCL stays inside point_cloud.cc (its headers are slow to compile).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "core/common/status.h"

namespace tunnelsam {

struct LidarPoint {
  Eigen::Vector3f p = Eigen::Vector3f::Zero();  // lidar frame [m]
  float intensity = 0;
  uint16_t ring = 0;
  float t = 0;  // seconds since scan start
};

struct LidarScan {
  int64_t t_ns = 0;  // scan start
  std::vector<LidarPoint> points;
};

struct PcdReadReport {
  size_t total = 0;       // points in the file
  size_t non_finite = 0;  // dropped: NaN/inf coordinates
  bool has_ring = false, has_time = false, has_intensity = false;
};

// Reads x y z (required) and intensity, ring, t (optional: zero when absent). Points with
// non-finite coordinates are dropped and counted. Errors name the file.
Status ReadLidarPcd(const std::string& path, LidarScan* scan, PcdReadReport* report = nullptr);
// Binary PCD with fields x y z intensity ring t.
Status WriteLidarPcd(const std::string& path, const LidarScan& scan);

// Plain PLY point cloud (ASCII), optional per-point RGB.
Status WritePointsPly(const std::string& path, const std::vector<Eigen::Vector3f>& points,
                      const std::vector<Eigen::Matrix<uint8_t, 3, 1>>* colors = nullptr);

}  // namespace tunnelsam

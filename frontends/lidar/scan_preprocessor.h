// Lidar scan preprocessing (thesis §6.3.1, §7.1), the first stage of the lidar frontend:
// drop NaN/zero returns, de-skew every point to the scan start with a constant-twist
// motion estimate and its own time stamp, trim to a range window, voxel-filter, and
// estimate normals and curvature from k nearest neighbours (PCL), with each point's
// measurement covariance. Planar (2D) scans (calibration rings = 1) get no normals; their
// points serve as cylinder residuals only. PCL stays inside the .cc (slow headers).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/io/calibration.h"
#include "core/io/point_cloud.h"

namespace tunnelsam {

struct LidarPreprocessConfig {
  double min_range = 0.3;  // closer returns (the robot itself) are dropped [m]
  double max_range = 8.0;  // range trim [m] (thesis: 5-12 m)
  double voxel = 0.05;     // voxel filter leaf [m] (thesis: 3-5 cm)
  // Near the sensor (within near_range), the returns of voxels holding fewer than
  // near_min_points are dropped (the limit stays below the count of a typical near return's
  // voxel, so a sparser scanner keeps them all). There a surface is sampled densely, and a
  // voxel with one or two returns holds the tail of the range noise (3 cm on a VLP-16), behind
  // the wall more often than in front of it (the beams fan out); each voxel is one point, so
  // those tails biased the near returns by millimetres. The simulated VLP-16 resting on a
  // penstock's floor: the knot below it 7 mm too wide and 8 mm too high, the window's pose at
  // take-off 1 cm low (10 sigma; 0.1 mm without range noise). A limit on every voxel (PCL's)
  // found false end walls on 8 of 24 flights; farther out every voxel is sparse.
  // Off (1) by default: at 3, the 24 flights' own-map cross-section improved (y / z 0.23 / 0.37
  // -> 0.19 / 0.26 cm, batch 0.14 / 0.18 -> 0.11 / 0.14) and no inclination exceeded 0.5 deg,
  // but the tags test's window error grew 2.1 cm after the first tag (seed 4; limit 2 cm).
  // docs/ESTIMATOR.md, "Measured 2026-12-25 (3)".
  double near_range = 2.5;  // [m]
  int near_min_points = 1;
  double feature_voxel = 0.10;  // output points: one per voxel of this size [m] (<= voxel: all)
  // "grid" (moment grid over the feature voxels; ~3x faster than kNN, same knot accuracy,
  // but normals rotate about the axis where a block holds two nearly parallel ring
  // segments: p95 16 vs 5 deg from radial on exact scans) or "knn" (PCL kd-tree, k nearest).
  // See docs/LIDAR_FRONTEND.md.
  std::string normal_method = "grid";
  int normal_k = 40;         // knn: neighbours (spans >= 3 VLP-16 rings)
  int grid_min_points = 12;  // grid: fewer fine points in the 3x3x3 block: use 5x5x5
  bool deskew = true;        // move points to the scan start with the motion estimate
  // De-skew motion (the estimator's): the IMU's prediction at this many evenly spaced times
  // over the sweep (ScanMotion::steps, interpolated per firing); 1: one constant twist. 1 by
  // default: on the simulated flights 10 steps change the estimate only within its spread
  // over seeds (docs/LIDAR_FRONTEND.md); a robot that turns fast should use 10.
  int deskew_steps = 1;

  bool IsValid(std::string* why) const {
    if (!(min_range >= 0 && max_range > min_range && voxel > 0 && feature_voxel >= 0 &&
          near_range >= 0 && near_min_points >= 0 && normal_k >= 3 && grid_min_points >= 3 &&
          deskew_steps >= 1 && (normal_method == "grid" || normal_method == "knn"))) {
      if (why)
        *why =
            "lidar preprocess: need 0 <= min_range < max_range, voxel > 0, near_range >= 0, "
            "near_min_points >= 0, normal_k >= 3, deskew_steps >= 1, normal_method grid or knn";
      return false;
    }
    return true;
  }
  template <class V>
  void Visit(V& v) {
    v("min_range", min_range, "drop closer returns [m]");
    v("max_range", max_range, "range trim [m]");
    v("voxel", voxel, "voxel filter leaf size [m]");
    v("near_range", near_range, "voxels closer than this need near_min_points returns [m]");
    v("near_min_points", near_min_points,
      "fewest returns of a voxel within near_range (sparse ones there are range-noise tails)");
    v("feature_voxel", feature_voxel, "output (feature) points: one per voxel of this size [m]");
    v("normal_method", normal_method, "grid (3x3x3 feature voxels) or knn (PCL kd-tree)");
    v("grid_min_points", grid_min_points, "grid: widen the 3x3x3 support below this count");
    v("normal_k", normal_k, "nearest neighbours for normals and curvature");
    v("deskew", deskew, "de-skew points to the scan start with the motion estimate");
    v("deskew_steps", deskew_steps,
      "de-skew with the IMU's motion at this many times over the sweep (1: constant twist)");
  }
};

// The lidar's motion over one scan, in its frame at the scan start. Without `steps`: a
// constant twist, a point measured at time t (since the start) in the then-current frame is
// at Exp(omega t) p + v t in the start frame. With `steps` (the lidar's pose in the start
// frame at increasing times, the first at t = 0, as the IMU integrated them): the pose at t
// interpolated between the two around it (slerp, linear), extrapolated with the nearest
// step's twist outside them. A constant twist is wrong where the rate changes within a
// sweep: in the straight tube's 180-degree turn (2.3 rad/s^2) it misplaces a point by
// alpha T^2 / 8 = 2.9 mrad in yaw halfway through the sweep, 1.4 cm at 5 m.
struct ScanMotionStep {
  double t = 0;  // since the scan start [s]
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
};
struct ScanMotion {
  Eigen::Vector3d v_L = Eigen::Vector3d::Zero();      // the constant twist [m/s] ...
  Eigen::Vector3d omega_L = Eigen::Vector3d::Zero();  // ... [rad/s], used without steps
  std::vector<ScanMotionStep> steps;                  // empty or >= 2, t strictly increasing
  // The start-frame pose of the lidar at time t.
  void At(double t, Eigen::Matrix3d* R, Eigen::Vector3d* p) const;
};

struct ProcessedPoint {
  Eigen::Vector3f p = Eigen::Vector3f::Zero();    // lidar frame at the scan start [m]
  Eigen::Vector3f n = Eigen::Vector3f::Zero();    // unit normal, towards the sensor
  float curvature = 0;                            // smallest eigenvalue / sum (PCL)
  Eigen::Matrix3f cov = Eigen::Matrix3f::Zero();  // measurement covariance of p [m^2]
  float normal_sigma = 0;                         // angular std of n [rad] (NormalSigma)
  bool has_normal = true;  // false for planar (2D) scanners: n, curvature are zero
};

struct PreprocessStats {
  size_t input = 0, non_finite = 0, zero = 0, out_of_range = 0, after_voxel = 0, no_normal = 0;
  size_t sparse_near = 0;  // returns dropped with their sparse near voxels (near_min_points)
  double ms_deskew = 0, ms_voxel = 0, ms_normals = 0;
};

struct ProcessedScan {
  int64_t t_ns = 0;
  std::vector<ProcessedPoint> points;
  PreprocessStats stats;
};

// Measurement covariance of a return at p (lidar frame): range noise along the beam and
// angular noise across it, sigma_r^2 e_r e_r^T + (|p| sigma_az)^2 e_az e_az^T +
// (|p| sigma_el)^2 e_el e_el^T. Thesis eq. 6.8-6.10 write the pixel-frame covariance with
// a 1/range factor although the text says it grows with range; this is the growing form.
Eigen::Matrix3d LidarPointCovariance(const Eigen::Vector3d& p, const LidarCalibration& calib);

// Angular standard deviation of a kNN normal (thesis eq. 6.7/6.11 to first order): noise of
// variance `var_along_normal` on k points whose scatter (normalised by k) has the smallest
// and middle eigenvalues given [m^2]; the sigma of the worse tilt axis.
float NormalSigma(float var_along_normal, float smallest, float middle, int k);

// Empty input gives an empty result (not an error). `motion` may be null (no de-skew).
Status PreprocessScan(const LidarScan& scan, const LidarCalibration& calib,
                      const LidarPreprocessConfig& config, const ScanMotion* motion,
                      ProcessedScan* out);

}  // namespace tunnelsam

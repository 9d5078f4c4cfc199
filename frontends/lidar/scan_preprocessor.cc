#include "frontends/lidar/scan_preprocessor.h"

#include <pcl/common/centroid.h>
#include <pcl/common/eigen.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/point_types.h>
#include <pcl/search/kdtree.h>

#include <chrono>
#include <cmath>

#include "core/geometry/so3.h"

namespace tunnelsam {
namespace {

constexpr double kNormalMargin = 1.0;  // [m]

double Ms(std::chrono::steady_clock::time_point a) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - a).count();
}

}  // namespace

Eigen::Matrix3d LidarPointCovariance(const Eigen::Vector3d& p, const LidarCalibration& c) {
  const double r = p.norm();
  if (!(r > 1e-9)) return Eigen::Matrix3d::Identity() * c.range_noise_sigma * c.range_noise_sigma;
  const Eigen::Vector3d er = p / r;
  Eigen::Vector3d eaz(-p.y(), p.x(), 0);
  if (eaz.norm() < 1e-12) eaz = Eigen::Vector3d::UnitY();
  eaz.normalize();
  const Eigen::Vector3d eel = er.cross(eaz);
  const double sa = r * c.angular_noise_sigmas.x(), se = r * c.angular_noise_sigmas.y();
  return c.range_noise_sigma * c.range_noise_sigma * er * er.transpose() +
         sa * sa * eaz * eaz.transpose() + se * se * eel * eel.transpose();
}

float NormalSigma(float var_along_normal, float smallest, float middle, int k) {
  // First-order propagation of eq. 6.11/6.16 for noise along the normal: the tilt about the
  // in-plane axis e_m is sum_j ((p_j - mu).e_m) noise_j / (k (lambda_m - lambda_0)), of
  // variance sigma^2 lambda_m / (k (lambda_m - lambda_0)^2); e_1 (middle) is the worse axis.
  const float gap = std::max(middle - smallest, 1e-12f);
  return std::sqrt(std::max(var_along_normal, 1e-12f) * middle / (k * gap * gap));
}

Status PreprocessScan(const LidarScan& scan, const LidarCalibration& calib,
                      const LidarPreprocessConfig& c, const ScanMotion* motion,
                      ProcessedScan* out) {
  std::string why;
  if (!c.IsValid(&why)) return Status::Error(why);
  ProcessedScan res;
  res.t_ns = scan.t_ns;
  PreprocessStats& st = res.stats;
  st.input = scan.points.size();
  auto t0 = std::chrono::steady_clock::now();
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  cloud->reserve(scan.points.size());
  const bool deskew = c.deskew && motion;
  for (const LidarPoint& lp : scan.points) {
    if (!lp.p.allFinite() || !std::isfinite(lp.t)) {
      ++st.non_finite;
      continue;
    }
    const double r = lp.p.norm();
    if (r < 1e-6) {
      ++st.zero;  // "no return" encoded as the origin by some drivers
      continue;
    }
    // Keep a margin beyond max_range for the normals: points at the trim boundary would
    // otherwise get one-sided neighbourhoods and tilted normals (they bias the axis).
    if (r < c.min_range || r > c.max_range + kNormalMargin) {
      ++st.out_of_range;
      continue;
    }
    Eigen::Vector3d p = lp.p.cast<double>();
    if (deskew) {
      const double t = lp.t;
      p = so3::Exp<double>(motion->omega_L * t) * p + motion->v_L * t;
    }
    cloud->push_back(pcl::PointXYZ(static_cast<float>(p.x()), static_cast<float>(p.y()),
                                   static_cast<float>(p.z())));
  }
  st.ms_deskew = Ms(t0);
  if (cloud->empty()) {
    *out = std::move(res);
    return Status::Ok();
  }
  t0 = std::chrono::steady_clock::now();
  pcl::PointCloud<pcl::PointXYZ>::Ptr filtered(new pcl::PointCloud<pcl::PointXYZ>);
  pcl::VoxelGrid<pcl::PointXYZ> voxel;
  voxel.setInputCloud(cloud);
  voxel.setLeafSize(c.voxel, c.voxel, c.voxel);
  voxel.filter(*filtered);
  st.after_voxel = filtered->size();
  // Normals with PCL's kd-tree and covariance/eigen routines (what pcl::NormalEstimation
  // does internally), looped here because the normal uncertainty needs all three
  // eigenvalues, which NormalEstimation reduces to the curvature.
  // Normals are computed at the points of a coarser "feature" voxel grid (the fitter and
  // the graph use a few thousand points per scan), each from its k nearest neighbours in
  // the fine cloud, so the support is as dense as before but there are fewer queries.
  pcl::PointCloud<pcl::PointXYZ>::Ptr features = filtered;
  if (c.feature_voxel > c.voxel) {
    features.reset(new pcl::PointCloud<pcl::PointXYZ>);
    pcl::VoxelGrid<pcl::PointXYZ> coarse;
    coarse.setInputCloud(filtered);
    coarse.setLeafSize(c.feature_voxel, c.feature_voxel, c.feature_voxel);
    coarse.filter(*features);
  }
  st.ms_voxel = Ms(t0);
  t0 = std::chrono::steady_clock::now();
  const size_t n = features->size();
  res.points.reserve(n);
  if (calib.rings <= 1) {
    // Planar scanner: the neighbours of a point are collinear, there is no surface normal.
    // The points still make cylinder residuals against the map.
    for (size_t i = 0; i < n; ++i) {
      const Eigen::Vector3f pi = features->points[i].getVector3fMap();
      if (pi.norm() > c.max_range) {
        ++st.out_of_range;
        continue;
      }
      ProcessedPoint q;
      q.p = pi;
      q.has_normal = false;
      q.cov = LidarPointCovariance(pi.cast<double>(), calib).cast<float>();
      res.points.push_back(q);
    }
  } else if (filtered->size() > static_cast<size_t>(c.normal_k)) {
    pcl::search::KdTree<pcl::PointXYZ> tree(false);  // unsorted results are enough
    tree.setInputCloud(filtered);
    std::vector<int> idx(c.normal_k);
    std::vector<float> d2(c.normal_k);
    for (size_t i = 0; i < n; ++i) {
      const Eigen::Vector3f pi = features->points[i].getVector3fMap();
      if (pi.norm() > c.max_range) {
        ++st.out_of_range;  // only there to support its neighbours' normals
        continue;
      }
      if (tree.nearestKSearch(features->points[i], c.normal_k, idx, d2) < 3) {
        ++st.no_normal;
        continue;
      }
      Eigen::Matrix3f S;
      Eigen::Vector4f mean;
      if (pcl::computeMeanAndCovarianceMatrix(*filtered, idx, S, mean) < 3 || !S.allFinite()) {
        ++st.no_normal;
        continue;
      }
      Eigen::Matrix3f V;
      Eigen::Vector3f ev;  // ascending
      pcl::eigen33(S, V, ev);
      const float sum = ev.sum();
      if (!(sum > 0) || !(ev[1] > 0)) {
        ++st.no_normal;
        continue;
      }
      ProcessedPoint q;
      q.p = pi;
      q.n = V.col(0).normalized();
      if (q.n.dot(pi) > 0) q.n = -q.n;  // towards the sensor
      q.curvature = ev[0] / sum;
      q.cov = LidarPointCovariance(pi.cast<double>(), calib).cast<float>();
      q.normal_sigma =
          NormalSigma(q.n.dot(q.cov * q.n), ev[0], ev[1], static_cast<int>(idx.size()));
      res.points.push_back(q);
    }
  } else {
    st.no_normal += n;
  }
  st.ms_normals = Ms(t0);
  *out = std::move(res);
  return Status::Ok();
}

}  // namespace tunnelsam

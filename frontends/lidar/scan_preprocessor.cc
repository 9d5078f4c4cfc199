#include "frontends/lidar/scan_preprocessor.h"

#include <pcl/features/normal_3d.h>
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
  st.ms_voxel = Ms(t0);
  t0 = std::chrono::steady_clock::now();
  pcl::PointCloud<pcl::Normal> normals;
  if (filtered->size() > static_cast<size_t>(c.normal_k)) {
    pcl::NormalEstimation<pcl::PointXYZ, pcl::Normal> ne;
    ne.setInputCloud(filtered);
    pcl::search::KdTree<pcl::PointXYZ>::Ptr tree(new pcl::search::KdTree<pcl::PointXYZ>);
    ne.setSearchMethod(tree);
    ne.setKSearch(c.normal_k);
    ne.setViewPoint(0, 0, 0);  // orient towards the sensor
    ne.compute(normals);
  }
  st.ms_normals = Ms(t0);
  res.points.reserve(filtered->size());
  for (size_t i = 0; i < filtered->size(); ++i) {
    if (filtered->points[i].getVector3fMap().norm() > c.max_range) {
      ++st.out_of_range;  // only there to support its neighbours' normals
      continue;
    }
    if (i >= normals.size() || !std::isfinite(normals[i].normal_x)) {
      ++st.no_normal;
      continue;
    }
    ProcessedPoint q;
    q.p = filtered->points[i].getVector3fMap();
    q.n = Eigen::Vector3f(normals[i].normal_x, normals[i].normal_y, normals[i].normal_z);
    q.curvature = normals[i].curvature;
    q.cov = LidarPointCovariance(q.p.cast<double>(), calib).cast<float>();
    res.points.push_back(q);
  }
  *out = std::move(res);
  return Status::Ok();
}

}  // namespace tunnelsam

#include "frontends/lidar/end_wall.h"

#include <pcl/ModelCoefficients.h>
#include <pcl/point_types.h>
#include <pcl/sample_consensus/method_types.h>
#include <pcl/sample_consensus/model_types.h>
#include <pcl/segmentation/sac_segmentation.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

namespace tunnelsam {

bool EndWallConfig::IsValid(std::string* why) const {
  if (!(distance_threshold > 0 && max_angle_deg > 0 && max_angle_deg < 90 && inner_fraction > 0 &&
        inner_fraction <= 1 && min_inliers >= 3 && min_inlier_fraction >= 0 &&
        min_inlier_fraction <= 1 && ransac_iterations >= 1 && min_extent >= 0 && min_aligned >= 0 &&
        min_aligned <= 1 && flatness >= 0 && match_distance > 0 && match_angle_deg > 0 &&
        see_through_margin >= 0 && max_see_through >= 0)) {
    if (why) {
      *why =
          "end walls: need distance_threshold > 0, 0 < max_angle_deg < 90, 0 < inner_fraction <= "
          "1, min_inliers >= 3, min_inlier_fraction in [0, 1], ransac_iterations >= 1, min_extent "
          ">= 0, min_aligned in [0, 1], flatness >= 0, match_distance > 0, "
          "see_through_margin >= 0, max_see_through >= 0, "
          "match_angle_deg > 0";
    }
    return false;
  }
  return true;
}

namespace {

// The wall beyond one chain end: `k` the end knot, `out_dir` its tangent pointing out of the
// chain.
bool FitWall(const ProcessedScan& scan, const KnotFitResult& fit, const Knot& k,
             const Eigen::Vector3d& out_dir, const EndWallConfig& c, EndWall* wall) {
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  std::vector<int> index;
  for (size_t i = 0; i < scan.points.size(); ++i) {
    if (fit.labels[i] != PointLabel::kUnmapped) continue;
    const Eigen::Vector3d p = scan.points[i].p.cast<double>();
    const Eigen::Vector3d d = p - k.r;
    const double along = d.dot(out_dir);
    if (along <= 0) continue;
    if ((d - along * out_dir).norm() > c.inner_fraction * k.rho) continue;
    cloud->push_back(
        pcl::PointXYZ(scan.points[i].p.x(), scan.points[i].p.y(), scan.points[i].p.z()));
    index.push_back(static_cast<int>(i));
  }
  wall->candidates = static_cast<int>(index.size());
  if (static_cast<int>(index.size()) < c.min_inliers) return false;
  pcl::SACSegmentation<pcl::PointXYZ> seg;
  seg.setOptimizeCoefficients(true);
  // PERPENDICULAR_PLANE: a plane perpendicular to the axis, i.e. its normal within eps of it.
  seg.setModelType(pcl::SACMODEL_PERPENDICULAR_PLANE);
  seg.setMethodType(pcl::SAC_RANSAC);
  seg.setAxis(out_dir.cast<float>());
  seg.setEpsAngle(c.max_angle_deg * M_PI / 180);
  seg.setDistanceThreshold(c.distance_threshold);
  seg.setMaxIterations(c.ransac_iterations);
  seg.setInputCloud(cloud);
  pcl::PointIndices inl;
  pcl::ModelCoefficients coef;
  seg.segment(inl, coef);
  if (coef.values.size() != 4 || static_cast<int>(inl.indices.size()) < c.min_inliers ||
      inl.indices.size() < c.min_inlier_fraction * index.size()) {
    return false;
  }
  // PCL's refinement re-selected the inliers around its least-squares plane, without the
  // angle constraint; the plane is refitted here to check the angle, orient the normal into
  // the tube and get the in-plane directions for the checks below.
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (int j : inl.indices) mean += scan.points[index[j]].p.cast<double>();
  mean /= inl.indices.size();
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  for (int j : inl.indices) {
    const Eigen::Vector3d e = scan.points[index[j]].p.cast<double>() - mean;
    S += e * e.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(S);
  // Extents (5th to 95th percentile) along the in-plane directions, and how many inliers
  // have their own (kNN / grid) normal along the plane's.
  auto extent = [&](int axis) {
    std::vector<double> x;
    for (int j : inl.indices) {
      x.push_back(es.eigenvectors().col(axis).dot(scan.points[index[j]].p.cast<double>() - mean));
    }
    std::sort(x.begin(), x.end());
    return x[x.size() * 95 / 100] - x[x.size() * 5 / 100];
  };
  int aligned = 0;
  for (int j : inl.indices) {
    const ProcessedPoint& q = scan.points[index[j]];
    aligned += q.has_normal && std::abs(q.n.cast<double>().dot(es.eigenvectors().col(0))) >
                                   std::cos(c.max_angle_deg * M_PI / 180);
  }
  if (aligned < c.min_aligned * inl.indices.size() || extent(1) < c.min_extent * k.rho) {
    return false;  // curved (a person) or a patch (a pole): not a wall across the tube
  }
  Eigen::Vector3d n = es.eigenvectors().col(0);
  if (n.dot(out_dir) > 0) n = -n;  // into the tube
  if (std::acos(std::min(1.0, -n.dot(out_dir))) > c.max_angle_deg * M_PI / 180) return false;
  wall->n = n;
  wall->centroid = mean;
  wall->d = n.dot(mean);
  if (n.dot(k.r) - wall->d <= 0) return false;  // the end knot must be on the tube side
  double sq = 0;
  wall->inliers.clear();
  for (int j : inl.indices) {
    const double e = n.dot(scan.points[index[j]].p.cast<double>()) - wall->d;
    if (std::abs(e) > c.distance_threshold) continue;
    sq += e * e;
    wall->inliers.push_back(index[j]);
  }
  if (static_cast<int>(wall->inliers.size()) < c.min_inliers) return false;
  int behind = 0;  // scan points inside the tube that the lidar saw through the "wall"
  for (const ProcessedPoint& q : scan.points) {
    const Eigen::Vector3d p = q.p.cast<double>();
    if (n.dot(p) - wall->d > -c.see_through_margin) continue;
    const Eigen::Vector3d e = p - k.r;
    behind += (e - e.dot(out_dir) * out_dir).norm() < 1.3 * k.rho;
  }
  if (behind > c.max_see_through * wall->inliers.size()) return false;
  wall->rms = std::sqrt(sq / wall->inliers.size());
  return true;
}

}  // namespace

Status DetectEndWalls(const ProcessedScan& scan, const KnotFitResult& fit,
                      const EndWallConfig& config, std::vector<EndWall>* out) {
  std::string why;
  if (!config.IsValid(&why)) return Status::Error(why);
  out->clear();
  if (fit.knots.empty() || fit.labels.size() != scan.points.size()) return Status::Ok();
  for (int end : {+1, -1}) {
    const Knot& k = (end > 0 ? fit.knots.back() : fit.knots.front()).knot;
    EndWall w;
    w.end = end;
    if (FitWall(scan, fit, k, end * k.t, config, &w)) out->push_back(std::move(w));
  }
  return Status::Ok();
}

}  // namespace tunnelsam

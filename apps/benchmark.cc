#include "apps/benchmark.h"

#include <pcl/ModelCoefficients.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/segmentation/sac_segmentation.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>

#include "factors/tag_corner_factor.h"

namespace tunnelsam::app {

bool BenchmarkConfig::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = std::string("benchmark: ") + m;
    return false;
  };
  if (!(fake_odom_translation_noise > 0 && fake_odom_rotation_noise > 0)) {
    return fail("fake_odom noises must be > 0");
  }
  if (!(minimum_viewing_angle >= 0 && minimum_viewing_angle < 90 && minimum_tag_area >= 0 &&
        max_subgraph_error >= 0)) {
    return fail("gates: minimum_viewing_angle in [0, 90), area and subgraph error >= 0");
  }
  if (!(pixel_noise > 0 && extrinsic_sigma > 0 && max_tag_sigma > 0 && max_tag_sigma_ratio >= 1)) {
    return fail("pixel_noise, extrinsic_sigma, max_tag_sigma > 0 and max_tag_sigma_ratio >= 1");
  }
  if (!(level_plane_threshold > 0 && min_level_tags >= 3)) {
    return fail("level_plane_threshold > 0 and min_level_tags >= 3");
  }
  return true;
}

Status MakeTagSlamInputs(const std::vector<CameraCalibration>& cameras,
                         const std::vector<ImageDetections>& images, double tag_size,
                         const BenchmarkConfig& config, TagSlamInputs* out, int* anchor_tag) {
  if (std::string why; !config.IsValid(&why)) return Status::Error(why);
  if (!(tag_size > 0)) return Status::Error("benchmark: tag size must be > 0");
  *out = TagSlamInputs();
  out->dir = "(benchmark)";
  // The anchor: the largest tag of the earliest image that has one large enough.
  int anchor = -1;
  int64_t anchor_t = std::numeric_limits<int64_t>::max();
  double anchor_area = 0;
  for (const ImageDetections& im : images) {
    for (const TagDetection& d : im.detections) {
      if (d.area < config.minimum_tag_area) continue;
      if (im.t_ns < anchor_t || (im.t_ns == anchor_t && d.area > anchor_area)) {
        anchor = d.id, anchor_t = im.t_ns, anchor_area = d.area;
      }
    }
  }
  if (anchor < 0) return Status::Error("benchmark: no tag detected in any image");
  *anchor_tag = anchor;

  TagslamConfig& c = out->config;
  c.minimum_viewing_angle = config.minimum_viewing_angle;
  c.minimum_tag_area = config.minimum_tag_area;
  c.max_subgraph_error = config.max_subgraph_error;
  c.pixel_noise = config.pixel_noise;
  c.use_approximate_sync = true;
  c.warn_unknown_tags = false;
  c.default_body = "tunnel";
  TagslamBody tunnel;
  tunnel.name = "tunnel";
  tunnel.is_static = true;
  tunnel.default_tag_size = tag_size;
  TagslamPosePrior fixed;
  fixed.position_noise.setConstant(1e-6);
  fixed.rotation_noise.setConstant(1e-6);
  tunnel.pose = fixed;
  TagslamTag t;
  t.id = anchor;
  t.size = tag_size;
  t.pose = fixed;
  tunnel.tags.push_back(t);
  TagslamBody rig;
  rig.name = "rig";
  rig.is_static = false;
  rig.fake_odom_translation_noise = config.fake_odom_translation_noise;
  rig.fake_odom_rotation_noise = config.fake_odom_rotation_noise;
  c.bodies = {tunnel, rig};

  Eigen::Matrix<double, 6, 6> R = Eigen::Matrix<double, 6, 6>::Identity() / config.extrinsic_sigma;
  for (const CameraCalibration& cal : cameras) {
    if (!cal.T_cam_imu) {
      return Status::Error("benchmark: camera " + cal.name + " has no T_cam_imu in the camchain");
    }
    TagslamCamera tc;
    tc.calibration = cal;
    tc.rostopic = "/" + cal.name + "/image_raw";
    tc.tagtopic = "/" + cal.name + "/tags";
    tc.rig_body = "rig";
    out->cameras.push_back(tc);
    TagslamCameraPose cp;
    cp.camera = cal.name;
    cp.T_rig_cam = TagslamPose{cal.T_cam_imu->Inverse(), R};
    out->camera_poses.push_back(cp);
  }
  for (const ImageDetections& im : images) {
    if (im.cam < 0 || im.cam >= static_cast<int>(cameras.size())) {
      return Status::Error("benchmark: detections of unknown camera " + std::to_string(im.cam));
    }
    BagTagArray a;
    a.topic = out->cameras[im.cam].tagtopic;
    a.frame_id = cameras[im.cam].name;
    a.stamp_ns = im.t_ns;
    for (const TagDetection& d : im.detections) {
      BagTag bt;
      bt.id = d.id;
      bt.hamming = d.hamming;
      // libapriltag puts pixel centres at +0.5; TagSLAM's detections (and our camera
      // models) at integers.
      bt.center = d.center - Eigen::Vector2d(0.5, 0.5);
      for (int k = 0; k < 4; ++k) bt.corners[k] = d.corners[k] - Eigen::Vector2d(0.5, 0.5);
      a.tags.push_back(bt);
    }
    out->bag.tag_arrays.push_back(std::move(a));
  }
  std::stable_sort(
      out->bag.tag_arrays.begin(), out->bag.tag_arrays.end(),
      [](const BagTagArray& a, const BagTagArray& b) { return a.stamp_ns < b.stamp_ns; });
  // Arrival order for the approximate sync: as a recorder would have received them.
  for (size_t i = 0; i < out->bag.tag_arrays.size(); ++i) out->bag.tag_arrays[i].sequence = i;
  return Status::Ok();
}

Status FitLevelPlane(const std::map<int, Pose>& tags, const BenchmarkConfig& config,
                     LevelPlane* out) {
  *out = LevelPlane();
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  std::vector<int> ids;
  for (const auto& [id, T] : tags) {
    if (!T.p.allFinite()) continue;
    cloud->push_back(pcl::PointXYZ(T.p.x(), T.p.y(), T.p.z()));
    ids.push_back(id);
  }
  if (static_cast<int>(ids.size()) < config.min_level_tags) {
    return Status::Error("level plane: only " + std::to_string(ids.size()) + " tags in the map");
  }
  pcl::SACSegmentation<pcl::PointXYZ> sac;
  sac.setModelType(pcl::SACMODEL_PLANE);
  sac.setMethodType(pcl::SAC_RANSAC);
  sac.setDistanceThreshold(config.level_plane_threshold);
  sac.setMaxIterations(2000);
  sac.setInputCloud(cloud);
  pcl::PointIndices inliers;
  pcl::ModelCoefficients coef;
  sac.segment(inliers, coef);
  if (static_cast<int>(inliers.indices.size()) < config.min_level_tags) {
    return Status::Error("level plane: the largest plane of tag centres holds " +
                         std::to_string(inliers.indices.size()) + " tags (need " +
                         std::to_string(config.min_level_tags) + "; a level tag line on both " +
                         "sides of the tunnel)");
  }
  // Least-squares plane of the inliers (PCA).
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (int i : inliers.indices) mean += tags.at(ids[i]).p;
  mean /= static_cast<double>(inliers.indices.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  Eigen::Vector3d mean_y = Eigen::Vector3d::Zero();
  for (int i : inliers.indices) {
    const Pose& T = tags.at(ids[i]);
    cov += (T.p - mean) * (T.p - mean).transpose();
    mean_y += T.q.toRotationMatrix().col(1);
    out->tags.push_back(ids[i]);
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  if (es.eigenvalues()(1) < 1e-4 * es.eigenvalues()(2) || es.eigenvalues()(2) <= 0) {
    return Status::Error("level plane: the level tags lie on a line (tags on one side only?)");
  }
  Eigen::Vector3d n = es.eigenvectors().col(0);
  if (std::abs(n.dot(mean_y)) < 0.1 * static_cast<double>(inliers.indices.size())) {
    return Status::Error("level plane: the level tags' y axes do not tell up from down");
  }
  if (n.dot(mean_y) < 0) n = -n;
  out->normal = n;
  out->offset = n.dot(mean);
  for (int id : out->tags) out->distance[id] = n.dot(tags.at(id).p) - out->offset;
  out->R_up = Eigen::Quaterniond::FromTwoVectors(n, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return Status::Ok();
}

std::vector<FrameReprojection> ReprojectionPerFrame(const TagSlamInputs& in, const TagSlam& slam,
                                                    double tag_size) {
  const TagSlamSolution& s = slam.solution();
  std::vector<FrameReprojection> out;
  auto rig = s.dynamic_bodies.find("rig");
  auto tunnel = s.static_bodies.find("tunnel");
  if (rig == s.dynamic_bodies.end() || tunnel == s.static_bodies.end()) return out;
  std::map<int64_t, std::vector<double>> by_frame;
  for (const TagSlam::CornerRecord& r : slam.AcceptedDetections()) {
    auto T_rig = rig->second.find(r.t_ns);
    auto T_tag = s.tags.find(r.tag_id);
    const std::string& cam = in.cameras.at(r.camera).calibration.name;
    auto T_cam = s.cameras.find(cam);
    if (T_rig == rig->second.end() || T_tag == s.tags.end() || T_cam == s.cameras.end()) continue;
    const Pose T_C_tag = (T_rig->second * T_cam->second).Inverse() * tunnel->second * T_tag->second;
    for (int k = 0; k < 4; ++k) {
      Eigen::Vector2d uv;
      if (!in.cameras[r.camera].calibration.model.Project(
              T_C_tag * TagCornerFactor::Corner(k, tag_size), &uv)) {
        continue;
      }
      by_frame[r.t_ns].push_back((uv - r.uv[k]).norm());
    }
  }
  for (auto& [t, e] : by_frame) {
    FrameReprojection f;
    f.t_ns = t;
    f.corners = static_cast<int>(e.size());
    std::sort(e.begin(), e.end());
    double sum = 0, sq = 0;
    for (double v : e) sum += v, sq += v * v;
    f.mean = sum / e.size();
    f.median = e[e.size() / 2];
    f.min = e.front();
    f.max = e.back();
    f.stddev = std::sqrt(std::max(0.0, sq / e.size() - f.mean * f.mean));
    out.push_back(f);
  }
  return out;
}

std::vector<AdjacentTags> AdjacentLevelTags(const std::map<int, Pose>& tags,
                                            const std::vector<int>& level, const KnotChain& spine,
                                            const std::map<int, Pose>& truth) {
  std::map<int, std::vector<std::pair<double, int>>> sides;  // side -> (s, id)
  for (int id : level) {
    auto it = tags.find(id);
    if (it == tags.end()) continue;
    const LocalPosition lp = spine.ToLocal(it->second.p);
    if (lp.beyond_end) continue;
    sides[lp.y >= 0 ? 1 : -1].push_back({lp.s, id});
  }
  std::vector<AdjacentTags> out;
  for (auto& [side, v] : sides) {
    std::sort(v.begin(), v.end());
    std::vector<double> ds;
    for (size_t i = 1; i < v.size(); ++i) ds.push_back(v[i].first - v[i - 1].first);
    if (ds.empty()) continue;
    std::vector<double> sorted = ds;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double max_ds = 1.5 * sorted[sorted.size() / 2];
    for (size_t i = 1; i < v.size(); ++i) {
      if (ds[i - 1] > max_ds) continue;  // a tag missing in between
      AdjacentTags a;
      a.side = side;
      a.id1 = v[i - 1].second;
      a.id2 = v[i].second;
      a.distance = (tags.at(a.id1).p - tags.at(a.id2).p).norm();
      auto t1 = truth.find(a.id1), t2 = truth.find(a.id2);
      a.true_distance =
          t1 != truth.end() && t2 != truth.end() ? (t1->second.p - t2->second.p).norm() : NAN;
      out.push_back(a);
    }
  }
  return out;
}

std::vector<StampedPose> Transformed(const Pose& T, const std::vector<StampedPose>& series) {
  std::vector<StampedPose> out;
  out.reserve(series.size());
  for (const StampedPose& p : series) out.push_back({p.t, T * p.T_W_B});
  return out;
}

bool AlignSeriesFourDof(const std::vector<StampedPose>& est, const std::vector<StampedPose>& ref,
                        Pose* T_ref_est, int* matched) {
  std::vector<Eigen::Vector3d> a, b;
  for (const StampedPose& r : ref) {
    Pose T;
    if (InterpolatePose(est, r.t, &T)) {
      a.push_back(T.p);
      b.push_back(r.T_W_B.p);
    }
  }
  if (matched) *matched = static_cast<int>(a.size());
  if (a.size() < 3) return false;
  *T_ref_est = AlignFourDof(a, b);
  std::vector<double> r;
  for (size_t i = 0; i < a.size(); ++i) r.push_back((*T_ref_est * a[i] - b[i]).norm());
  std::vector<double> sorted = r;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  const double keep = std::max(3 * sorted[sorted.size() / 2], 0.05);
  std::vector<Eigen::Vector3d> a2, b2;
  for (size_t i = 0; i < a.size(); ++i) {
    if (r[i] <= keep) a2.push_back(a[i]), b2.push_back(b[i]);
  }
  if (a2.size() >= 3 && a2.size() < a.size()) *T_ref_est = AlignFourDof(a2, b2);
  return true;
}

LocalDifference CompareLocal(const std::vector<LocalEstimate>& a,
                             const std::vector<LocalEstimate>& b) {
  LocalDifference d;
  const double deg = 180 / M_PI;
  double sy = 0, sz = 0, sr = 0, sp = 0, sw = 0, ay = 0, az = 0;
  for (const LocalEstimate& e : b) {
    auto it = std::lower_bound(a.begin(), a.end(), e.t_ns,
                               [](const LocalEstimate& x, int64_t t) { return x.t_ns < t; });
    if (it == a.end() || (it == a.begin() && it->t_ns != e.t_ns)) continue;
    LocalEstimate x = *it;
    if (it->t_ns != e.t_ns) {
      const LocalEstimate& p = *std::prev(it);
      if (it->t_ns - p.t_ns > 250'000'000) continue;  // a gap: no interpolation across it
      const double f = double(e.t_ns - p.t_ns) / double(it->t_ns - p.t_ns);
      auto lerp = [&](double u, double v) { return u + f * (v - u); };
      auto alerp = [&](double u, double v) { return u + f * std::remainder(v - u, 2 * M_PI); };
      x.y = lerp(p.y, it->y);
      x.z = lerp(p.z, it->z);
      x.roll = alerp(p.roll, it->roll);
      x.pitch = alerp(p.pitch, it->pitch);
      x.yaw = alerp(p.yaw, it->yaw);
    }
    const double dy = x.y - e.y, dz = x.z - e.z;
    const double dr = std::remainder(x.roll - e.roll, 2 * M_PI) * deg;
    const double dp = std::remainder(x.pitch - e.pitch, 2 * M_PI) * deg;
    const double dw = std::remainder(x.yaw - e.yaw, 2 * M_PI) * deg;
    sy += dy * dy, sz += dz * dz, sr += dr * dr, sp += dp * dp, sw += dw * dw;
    ay += std::abs(dy), az += std::abs(dz);
    ++d.n;
  }
  if (d.n == 0) return d;
  const double n = static_cast<double>(d.n);
  d.y_rms = std::sqrt(sy / n), d.z_rms = std::sqrt(sz / n);
  d.roll_rms = std::sqrt(sr / n), d.pitch_rms = std::sqrt(sp / n), d.yaw_rms = std::sqrt(sw / n);
  d.y_mean_abs = ay / n, d.z_mean_abs = az / n;
  return d;
}

}  // namespace tunnelsam::app

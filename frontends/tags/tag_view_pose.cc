#include "frontends/tags/tag_view_pose.h"

#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <vector>

#include "factors/tag_corner_factor.h"

namespace tunnelsam {

Status EstimateTagViewPose(const CameraModel& camera, double tag_size,
                           const std::array<Eigen::Vector2d, 4>& corners, TagViewPose* out) {
  if (!(tag_size > 0)) return Status::Error("tag size must be > 0");
  std::vector<cv::Point3d> obj;
  std::vector<cv::Point2d> img;
  for (int k = 0; k < 4; ++k) {
    Eigen::Vector3d ray;
    if (!camera.Unproject(corners[k], &ray) || ray.z() < 1e-3) {
      return Status::Error("corner " + std::to_string(k) + " outside the camera's field of view");
    }
    const Eigen::Vector3d c = TagCornerFactor::Corner(k, tag_size);
    obj.emplace_back(c.x(), c.y(), c.z());
    img.emplace_back(ray.x() / ray.z(), ray.y() / ray.z());
  }
  std::vector<cv::Mat> rvecs, tvecs;
  cv::Mat errors;
  const cv::Matx33d K = cv::Matx33d::eye();
  int n = 0;
  try {
    n = cv::solvePnPGeneric(obj, img, K, cv::noArray(), rvecs, tvecs, false, cv::SOLVEPNP_IPPE,
                            cv::noArray(), cv::noArray(), errors);
  } catch (const cv::Exception& e) {
    return Status::Error(std::string("IPPE failed: ") + e.what());
  }
  if (n < 1) return Status::Error("IPPE found no pose");
  // IPPE's closed form loses accuracy close to a fronto-parallel view (8 deg off on an exact
  // head-on view): its best solution is refined by Levenberg-Marquardt, then both are ranked
  // by their reprojection RMS (normalised image coordinates).
  struct Sol {
    Pose T;
    double err;
  };
  std::vector<Sol> sols;
  for (int i = 0; i < n; ++i) {
    // Only IPPE's best solution is refined (the flipped one only enters the ambiguity ratio;
    // refining both cost 17 % of test_20's run).
    if (i == 0) {
      try {
        cv::solvePnPRefineLM(obj, img, K, cv::noArray(), rvecs[i], tvecs[i]);
      } catch (const cv::Exception&) {
      }
    }
    cv::Matx33d R;
    cv::Rodrigues(rvecs[i], R);
    Eigen::Matrix3d Re;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) Re(r, c) = R(r, c);
    const cv::Vec3d t(tvecs[i]);
    const Pose T(Re, Eigen::Vector3d(t[0], t[1], t[2]));
    double ss = 0;
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector3d X = T * TagCornerFactor::Corner(k, tag_size);
      if (!(X.z() > 0)) {
        ss = 1e300;
        break;
      }
      ss += (Eigen::Vector2d(X.x() / X.z(), X.y() / X.z()) - Eigen::Vector2d(img[k].x, img[k].y))
                .squaredNorm();
    }
    sols.push_back({T, std::sqrt(ss / 4)});
  }
  std::sort(sols.begin(), sols.end(), [](const Sol& a, const Sol& b) { return a.err < b.err; });
  out->T_cam_tag = sols[0].T;
  const Eigen::Matrix3d Re = sols[0].T.R();
  const double e0 = sols[0].err;
  const double e1 = sols.size() > 1 ? sols[1].err : 0.0;
  out->ambiguity_ratio = e1 > 1e-15 ? (e0 / e1) * (e0 / e1) : 0.0;
  const Eigen::Vector3d d = out->T_cam_tag.p.normalized();
  const Eigen::Vector3d normal = Re.col(2);
  out->viewing_angle_deg = std::asin(std::min(1.0, std::abs(normal.dot(d)))) * 180.0 / M_PI;
  double ss = 0;
  for (int k = 0; k < 4; ++k) {
    Eigen::Vector2d uv;
    if (!camera.Project(out->T_cam_tag * TagCornerFactor::Corner(k, tag_size), &uv)) {
      return Status::Error("IPPE pose does not project corner " + std::to_string(k));
    }
    ss += (uv - corners[k]).squaredNorm();
  }
  out->rms_px = std::sqrt(ss / 4);
  // Shoelace area of the quadrilateral.
  double a = 0;
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector2d& p = corners[k];
    const Eigen::Vector2d& q = corners[(k + 1) % 4];
    a += p.x() * q.y() - q.x() * p.y();
  }
  out->area_px = 0.5 * std::abs(a);
  return Status::Ok();
}

std::string FailedGate(const TagViewPose& view, const TagViewGates& gates) {
  if (gates.min_viewing_angle_deg > 0 && view.viewing_angle_deg < gates.min_viewing_angle_deg) {
    return "viewing_angle";
  }
  if (gates.min_area_px > 0 && view.area_px < gates.min_area_px) return "area";
  if (gates.ambiguity && view.viewing_angle_deg < gates.ambiguity_angle_deg &&
      view.ambiguity_ratio > gates.max_ambiguity_ratio) {
    return "ambiguity";
  }
  return "";
}

}  // namespace tunnelsam

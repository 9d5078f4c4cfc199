#include "frontends/tags/tag_view_pose.h"

#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <vector>

#include "core/geometry/so3.h"
#include "factors/tag_corner_factor.h"

namespace tunnelsam {
namespace {

// Levenberg-Marquardt on the pose of four points in normalised image coordinates (8
// residuals, 6 unknowns, left rotation perturbation). By hand because OpenCV's
// solvePnPRefineLM, which does the same, goes through cv::Mat and projectPoints' generic
// Jacobians for every iteration: it was 14 % of test_13's whole run (12.8 k detections; the
// single-view poses went from 22.8 to 9.1 % of it, perf, most of the rest being IPPE). Same
// termination idea as OpenCV's (20 iterations, step below float epsilon); the tag_slam test
// checks the result against OpenCV's refinement.
void RefinePose(const std::array<Eigen::Vector3d, 4>& X, const std::array<Eigen::Vector2d, 4>& m,
                Eigen::Matrix3d* R, Eigen::Vector3d* t) {
  auto cost = [&](const Eigen::Matrix3d& Rc, const Eigen::Vector3d& tc) {
    double c = 0;
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector3d P = Rc * X[k] + tc;
      if (!(P.z() > 1e-9)) return 1e300;
      c += (P.head<2>() / P.z() - m[k]).squaredNorm();
    }
    return c;
  };
  double c0 = cost(*R, *t);
  if (!(c0 < 1e300)) return;
  double lambda = 1e-3;
  for (int it = 0; it < 20; ++it) {
    Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> g = Eigen::Matrix<double, 6, 1>::Zero();
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector3d RX = *R * X[k];
      const Eigen::Vector3d P = RX + *t;
      const double iz = 1 / P.z();
      Eigen::Matrix<double, 2, 3> dproj;
      dproj << iz, 0, -P.x() * iz * iz, 0, iz, -P.y() * iz * iz;
      Eigen::Matrix<double, 2, 6> J;
      J.leftCols<3>() = -dproj * so3::Hat(RX);  // d/d(omega) of Exp(omega) R X
      J.rightCols<3>() = dproj;
      const Eigen::Vector2d r = P.head<2>() * iz - m[k];
      H.noalias() += J.transpose() * J;
      g.noalias() += J.transpose() * r;
    }
    bool accepted = false;
    for (int tries = 0; tries < 10 && !accepted; ++tries) {
      Eigen::Matrix<double, 6, 6> A = H;
      A.diagonal() *= 1 + lambda;
      const Eigen::Matrix<double, 6, 1> d = -A.ldlt().solve(g);
      if (!d.allFinite()) return;
      const Eigen::Matrix3d Rn = so3::Exp<double>(Eigen::Vector3d(d.head<3>())) * *R;
      const Eigen::Vector3d tn = *t + d.tail<3>();
      const double cn = cost(Rn, tn);
      if (cn < c0) {
        *R = Rn;
        *t = tn;
        const bool small = d.norm() < 1.2e-7 * (1 + t->norm()) || c0 - cn < 1e-20;
        c0 = cn;
        lambda = std::max(lambda / 10, 1e-9);
        accepted = true;
        if (small) return;
      } else {
        lambda *= 10;
      }
    }
    if (!accepted) return;
  }
}

}  // namespace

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
  const cv::Matx33d K = cv::Matx33d::eye();
  int n = 0;
  try {
    // No reprojection errors from OpenCV: they are computed below, after the refinement.
    // IPPE's square variant (the homography of the canonical square in closed form instead
    // of a normalised DLT: `tunnelsam tags` test_13 init 0.62 -> 0.52 s, every gate decision
    // as before) wants the corners as (-h, h), (h, h), (h, -h), (-h, -h): ours 3, 2, 1, 0.
    const std::vector<cv::Point3d> sq_obj = {obj[3], obj[2], obj[1], obj[0]};
    const std::vector<cv::Point2d> sq_img = {img[3], img[2], img[1], img[0]};
    n = cv::solvePnPGeneric(sq_obj, sq_img, K, cv::noArray(), rvecs, tvecs, false,
                            cv::SOLVEPNP_IPPE_SQUARE);
  } catch (const cv::Exception& e) {
    return Status::Error(std::string("IPPE failed: ") + e.what());
  }
  if (n < 1) return Status::Error("IPPE found no pose");
  // IPPE's closed form loses accuracy close to a fronto-parallel view (8 deg off on an exact
  // head-on view): its best solution is refined by Levenberg-Marquardt, then both are ranked
  // by their reprojection RMS (normalised image coordinates).
  std::array<Eigen::Vector3d, 4> X;
  std::array<Eigen::Vector2d, 4> m;
  for (int k = 0; k < 4; ++k) {
    X[k] = Eigen::Vector3d(obj[k].x, obj[k].y, obj[k].z);
    m[k] = Eigen::Vector2d(img[k].x, img[k].y);
  }
  struct Sol {
    Pose T;
    double err;
  };
  std::vector<Sol> sols;
  for (int i = 0; i < n; ++i) {
    cv::Matx33d R;
    cv::Rodrigues(rvecs[i], R);
    Eigen::Matrix3d Re;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) Re(r, c) = R(r, c);
    const cv::Vec3d tv(tvecs[i]);
    Eigen::Vector3d te(tv[0], tv[1], tv[2]);
    // Only IPPE's best solution is refined (the flipped one only enters the ambiguity ratio;
    // refining both cost 17 % of test_20's run with OpenCV's refinement).
    if (i == 0) RefinePose(X, m, &Re, &te);
    const Pose T(Re, te);
    double ss = 0;
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector3d P = T * X[k];
      if (!(P.z() > 0)) {
        ss = 1e300;
        break;
      }
      ss += (P.head<2>() / P.z() - m[k]).squaredNorm();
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

// The four corners of one AprilTag detection (issue 7; TagSLAM's model, ../shared/docs/
// TAGSLAM.md): X_C = T_rig_cam^-1 T_map_rig^-1 T_map_body T_body_tag c_k with the tag's
// corners c_k = (-l/2,-l/2,0), (l/2,-l/2,0), (l/2,l/2,0), (-l/2,l/2,0) (bottom-left,
// bottom-right, top-right, top-left, as libapriltag and TagSLAM order them), projected by the
// camera model (intrinsics fixed); r = (uv(X_C) - uv_measured) / pixel_noise, 8 residuals.
// Blocks (PoseManifold, [p, q]): T_map_rig, T_map_body, T_body_tag, T_rig_cam — set the ones
// that are fixed constant (a static body at the map origin, calibrated extrinsics).
// Jacobians: the pose chain in a 28-wide Jet (the four 7-vectors), chained with the camera
// model's analytic d uv / d X_C (the model is not templated). A corner outside the model's
// valid field of view makes the evaluation fail (Ceres rejects that step).
// Measured corners are in the camera model's pixel convention (pixel centres at integers);
// libapriltag reports pixel centres at +0.5 (tests/datasets/simulator_test.cc measures it),
// so its corners need 0.5 px subtracted; which convention TagSLAM's bags use is still to be
// checked against its reference solutions.
#pragma once

#include <ceres/jet.h>
#include <ceres/sized_cost_function.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>

#include "core/camera/camera_model.h"

namespace tunnelsam {

class TagCornerFactor final : public ceres::SizedCostFunction<8, 7, 7, 7, 7> {
 public:
  // `camera` must outlive the factor.
  TagCornerFactor(const CameraModel* camera, double tag_size,
                  const std::array<Eigen::Vector2d, 4>& corners_uv, double pixel_noise)
      : camera_(camera), half_(0.5 * tag_size), uv_(corners_uv), inv_sigma_(1.0 / pixel_noise) {}

  // Corner k of a tag of size l in the tag frame.
  static Eigen::Vector3d Corner(int k, double l) {
    const double h = 0.5 * l;
    return {k == 0 || k == 3 ? -h : h, k < 2 ? -h : h, 0.0};
  }

  bool Evaluate(double const* const* x, double* residuals, double** jacobians) const override {
    using J28 = ceres::Jet<double, 28>;
    using V3 = Eigen::Matrix<J28, 3, 1>;
    using Q = Eigen::Quaternion<J28>;
    V3 p[4];
    Q q[4];
    for (int b = 0; b < 4; ++b) {
      for (int i = 0; i < 3; ++i) p[b][i] = J28(x[b][i], 7 * b + i);
      q[b] = Q(J28(x[b][6], 7 * b + 6), J28(x[b][3], 7 * b + 3), J28(x[b][4], 7 * b + 4),
               J28(x[b][5], 7 * b + 5));
    }
    // T_cam_tag = T_rig_cam^-1 T_map_rig^-1 T_map_body T_body_tag.
    const Q q_map_tag = q[1] * q[2];
    const V3 p_map_tag = q[1] * p[2] + p[1];
    const Q q_rig_inv = q[0].conjugate(), q_cam_inv = q[3].conjugate();
    for (int k = 0; k < 4; ++k) {
      const V3 c = Corner(k, 2 * half_).cast<J28>();
      const V3 X_map = q_map_tag * c + p_map_tag;
      const V3 X_rig = q_rig_inv * (X_map - p[0]);
      const V3 X_cam = q_cam_inv * (X_rig - p[3]);
      const Eigen::Vector3d Xc(X_cam[0].a, X_cam[1].a, X_cam[2].a);
      Eigen::Vector2d uv;
      Eigen::Matrix<double, 2, 3> J_uv;
      if (!camera_->Project(Xc, &uv, jacobians ? &J_uv : nullptr)) return false;
      residuals[2 * k] = (uv.x() - uv_[k].x()) * inv_sigma_;
      residuals[2 * k + 1] = (uv.y() - uv_[k].y()) * inv_sigma_;
      if (!jacobians) continue;
      Eigen::Matrix<double, 3, 28> dX;
      for (int i = 0; i < 3; ++i) dX.row(i) = X_cam[i].v.transpose();
      const Eigen::Matrix<double, 2, 28> J = inv_sigma_ * J_uv * dX;
      for (int b = 0; b < 4; ++b) {
        if (!jacobians[b]) continue;
        Eigen::Map<Eigen::Matrix<double, 8, 7, Eigen::RowMajor>> Jb(jacobians[b]);
        Jb.middleRows<2>(2 * k) = J.middleCols<7>(7 * b);
      }
    }
    return true;
  }

 private:
  const CameraModel* camera_;
  double half_;
  std::array<Eigen::Vector2d, 4> uv_;
  double inv_sigma_;
};

}  // namespace tunnelsam

// The four corners of one AprilTag detection (issue 7; TagSLAM's model, ../shared/docs/
// TAGSLAM.md): X_C = T_rig_cam^-1 T_map_rig^-1 T_map_body T_body_tag c_k with the tag's
// corners c_k = (-l/2,-l/2,0), (l/2,-l/2,0), (l/2,l/2,0), (-l/2,l/2,0) (bottom-left,
// bottom-right, top-right, top-left, as libapriltag and TagSLAM order them), projected by the
// camera model (intrinsics fixed); r = (uv(X_C) - uv_measured) / pixel_noise, 8 residuals.
// Blocks (PoseManifold, [p, q]): T_map_rig, T_map_body, T_body_tag, T_rig_cam — set the ones
// that are fixed constant (a static body at the map origin, calibrated extrinsics).
// Jacobians: analytic (a 28-wide Jet through the pose chain cost 60 % of a TagSLAM-size
// batch), on the tangent space of PoseManifold, chained with the model's d uv / d X_C. A corner
// outside the model's valid field of view makes the evaluation fail (Ceres rejects that step).
// Measured corners are in the camera model's pixel convention (pixel centres at integers);
// libapriltag reports pixel centres at +0.5 (tests/datasets/simulator_test.cc measures it),
// so its corners need 0.5 px subtracted; which convention TagSLAM's bags use is still to be
// checked against its reference solutions.
#pragma once

#include <ceres/sized_cost_function.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>

#include "core/camera/camera_model.h"
#include "core/geometry/manifolds.h"
#include "core/geometry/so3.h"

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
    Eigen::Vector3d p[4];
    Eigen::Quaterniond q[4];
    for (int b = 0; b < 4; ++b) {
      p[b] = Eigen::Vector3d(x[b][0], x[b][1], x[b][2]);
      q[b] = Eigen::Quaterniond(x[b][6], x[b][3], x[b][4], x[b][5]);
    }
    const Eigen::Matrix3d Rr = q[0].toRotationMatrix(), Rb = q[1].toRotationMatrix(),
                          Rt = q[2].toRotationMatrix(), Rc = q[3].toRotationMatrix();
    const Eigen::Matrix3d RcT = Rc.transpose(), RcT_RrT = RcT * Rr.transpose();
    const Eigen::Matrix3d M_body = RcT_RrT * Rb;  // d X_cam / d (point in the body)
    const Eigen::Matrix3d* R[4] = {&Rr, &Rb, &Rt, &Rc};
    Eigen::Matrix<double, 4, 3, Eigen::RowMajor> Q[4];
    for (int b = 0; jacobians && b < 4; ++b) {
      if (jacobians[b]) Q[b] = QuatPlusJacobian(q[b]);
    }
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector3d c = Corner(k, 2 * half_);
      const Eigen::Vector3d a = Rt * c + p[2];                // in the body
      const Eigen::Vector3d m = Rb * a + p[1];                // in the map
      const Eigen::Vector3d g = Rr.transpose() * (m - p[0]);  // in the rig
      const Eigen::Vector3d X = RcT * (g - p[3]);             // in the camera
      Eigen::Vector2d uv;
      Eigen::Matrix<double, 2, 3> J_uv;
      if (!camera_->Project(X, &uv, jacobians ? &J_uv : nullptr)) return false;
      residuals[2 * k] = (uv.x() - uv_[k].x()) * inv_sigma_;
      residuals[2 * k + 1] = (uv.y() - uv_[k].y()) * inv_sigma_;
      if (!jacobians) continue;
      // Tangent Jacobians [d phi, d rho] (PoseManifold: R Exp(phi), p + R rho), written into
      // the ambient [p, q] columns so that J_ambient * PlusJacobian = J_tangent (the position
      // columns times R^T, the quaternion columns times the pseudo-inverse 4 Q^T of the
      // quaternion part Q of PlusJacobian).
      const Eigen::Matrix<double, 2, 3> Js = inv_sigma_ * J_uv;
      Eigen::Matrix<double, 3, 6> JX[4];
      JX[3] << so3::Hat<double>(X), -Eigen::Matrix3d::Identity();
      JX[0] << RcT * so3::Hat<double>(g), -RcT;
      JX[1] << -M_body * so3::Hat<double>(a), M_body;
      JX[2] << -M_body * Rt * so3::Hat<double>(c), M_body * Rt;
      for (int b = 0; b < 4; ++b) {
        if (!jacobians[b]) continue;
        const Eigen::Matrix<double, 2, 6> Jt = Js * JX[b];
        Eigen::Map<Eigen::Matrix<double, 8, 7, Eigen::RowMajor>> Jb(jacobians[b]);
        Jb.block<2, 3>(2 * k, 0) = Jt.rightCols<3>() * R[b]->transpose();
        Jb.block<2, 4>(2 * k, 3) = 4.0 * Jt.leftCols<3>() * Q[b].transpose();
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

// A tag detection in a keyframe's camera (issue 7, tags in the tunnel estimator): the four
// corners of TagCornerFactor with the rig = the keyframe body T_W_B, the static body = the
// world (identity) and the camera fixed in the keyframe body, T_B_C. T_B_C includes the
// motion from the keyframe's time to the image's (IMU-predicted, re-computed whenever the
// factor is rebuilt), so images between scans need no states of their own. Blocks
// (PoseManifold, [p, q]): T_W_B, T_W_tag. 8 residuals (pixels / pixel_noise).
#pragma once

#include <ceres/sized_cost_function.h>

#include "core/geometry/se3.h"
#include "factors/tag_corner_factor.h"

namespace tunnelsam {

class KeyframeTagFactor final : public ceres::SizedCostFunction<8, 7, 7> {
 public:
  // `camera` must outlive the factor.
  KeyframeTagFactor(const CameraModel* camera, double tag_size,
                    const std::array<Eigen::Vector2d, 4>& corners_uv, double pixel_noise,
                    const Pose& T_B_C)
      : corners_(camera, tag_size, corners_uv, pixel_noise) {
    PoseToBlock(T_B_C, T_B_C_);
  }

  bool Evaluate(double const* const* x, double* residuals, double** jacobians) const override {
    const double* blocks[4] = {x[0], kIdentity, x[1], T_B_C_};
    double* jac[4] = {nullptr, nullptr, nullptr, nullptr};
    if (jacobians) {
      jac[0] = jacobians[0];
      jac[2] = jacobians[1];
    }
    return corners_.Evaluate(blocks, residuals, jacobians ? jac : nullptr);
  }

 private:
  static constexpr double kIdentity[7] = {0, 0, 0, 0, 0, 0, 1};
  TagCornerFactor corners_;
  double T_B_C_[7];
};

}  // namespace tunnelsam

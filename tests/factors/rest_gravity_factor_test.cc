#include "factors/rest_gravity_factor.h"

#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include <array>
#include <memory>

#include "core/common/gravity.h"
#include "core/geometry/so3.h"

namespace tunnelsam {
namespace {

// [p, q xyzw] of a rotation (position irrelevant here).
std::array<double, 7> PoseBlock(const Eigen::Quaterniond& q) {
  return {0.3, -0.2, 1.0, q.x(), q.y(), q.z(), q.w()};
}

Eigen::Vector3d Residual(const ceres::CostFunction& f, const std::array<double, 7>& pose,
                         const std::array<double, 6>& bias) {
  const double* x[2] = {pose.data(), bias.data()};
  Eigen::Vector3d r;
  EXPECT_TRUE(f.Evaluate(x, r.data(), nullptr));
  return r;
}

TEST(RestGravityFactor, MeasuresTiltPlusBiasAlongTheAxesAndFollowsTheGyroRotation) {
  const double sigma = 2e-3;
  const Eigen::Quaterniond q_rest =
      so3::ExpQuat(Eigen::Vector3d(0.02, -0.05, 0.7));  // roll, pitch and some yaw at rest
  const Eigen::Vector3d b_acc(0.04, -0.03, 0.02);
  const Eigen::Vector3d f_mean = q_rest.conjugate() * Eigen::Vector3d(0, 0, kGravity) + b_acc;
  const std::array<double, 6> bias = {b_acc.x(), b_acc.y(), b_acc.z(), 0, 0, 0};

  // At the rest attitude itself: zero.
  std::unique_ptr<ceres::CostFunction> f(
      RestGravityFactor::Create(f_mean, Eigen::Matrix3d::Identity(), sigma));
  EXPECT_LT(Residual(*f, PoseBlock(q_rest), bias).norm(), 1e-9);

  // The keyframe 0.4 rad of yaw (body z) and a little roll later: dR carries it.
  const Eigen::Quaterniond dq = so3::ExpQuat(Eigen::Vector3d(0.01, 0.0, 0.4));
  std::unique_ptr<ceres::CostFunction> g(
      RestGravityFactor::Create(f_mean, dq.toRotationMatrix(), sigma));
  EXPECT_LT(Residual(*g, PoseBlock(q_rest * dq), bias).norm(), 1e-9);
  EXPECT_GT(Residual(*g, PoseBlock(q_rest), bias).norm(), 10.0);  // without dR: far off

  // A bias error alone shows as itself over sigma; a tilt about body y by d shows along body
  // x as g d (gravity leaks into x); tilt and bias together cancel along x — the pair the
  // accelerometer at rest cannot split, which it does measure as a sum.
  std::array<double, 6> b2 = bias;
  b2[1] += 0.006;
  const Eigen::Vector3d rb = Residual(*f, PoseBlock(q_rest), b2);
  EXPECT_NEAR(rb.y(), -0.006 / sigma, 1e-6);
  EXPECT_NEAR(rb.x(), 0, 1e-9);
  // (Level at rest for this part: with the rest's own pitch the tilt also moves gravity's
  // z component in B, by g d sin(pitch).)
  const Eigen::Quaterniond q_level = so3::ExpQuat(Eigen::Vector3d(0, 0, 0.7));
  const Eigen::Vector3d f_level = q_level.conjugate() * Eigen::Vector3d(0, 0, kGravity) + b_acc;
  f.reset(RestGravityFactor::Create(f_level, Eigen::Matrix3d::Identity(), sigma));
  const double d = 1e-3;
  const Eigen::Quaterniond q_tilt = q_level * so3::ExpQuat(Eigen::Vector3d(0, d, 0));
  const Eigen::Vector3d rt = Residual(*f, PoseBlock(q_tilt), bias);
  EXPECT_NEAR(std::abs(rt.x()), kGravity * d / sigma, 0.01 * kGravity * d / sigma);
  EXPECT_LT(std::abs(rt.z()), 0.01);
  std::array<double, 6> b3 = bias;
  b3[0] += rt.x() * sigma;  // the bias that explains the leak
  EXPECT_LT(Residual(*f, PoseBlock(q_tilt), b3).norm(), 0.01);
}

}  // namespace
}  // namespace tunnelsam

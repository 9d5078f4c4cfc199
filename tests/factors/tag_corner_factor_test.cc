// TagCornerFactor: zero residual at the poses that produced the measured corners (an
// equidistant fisheye, random rig/body/tag/camera poses), the pixel offset / noise for a
// shifted measurement, Jacobians of all four pose blocks against central differences on the
// pose manifold, and a failed evaluation for a tag behind the camera.
#include "factors/tag_corner_factor.h"

#include <gtest/gtest.h>

#include <random>

#include "core/geometry/manifolds.h"
#include "core/geometry/se3.h"
#include "tests/test_util.h"

namespace tunnelsam {
namespace {

void PoseArray(const Pose& T, double* x) {
  for (int i = 0; i < 3; ++i) x[i] = T.p[i];
  x[3] = T.q.x(), x[4] = T.q.y(), x[5] = T.q.z(), x[6] = T.q.w();
}

TEST(TagCornerFactor, ResidualsAndJacobians) {
  CameraModel cam;
  ASSERT_TRUE(CameraModel::Create(DistortionModel::kEquidistant,
                                  Eigen::Vector4d(470.3, 470.5, 639.7, 524.4),
                                  {-0.0132, -0.0099, 0.0121, -0.0045}, 1280, 1024, &cam)
                  .ok());
  std::mt19937_64 rng(11);
  std::normal_distribution<double> n(0, 1);
  PoseManifold pm;
  const double l = 0.165;
  int checked = 0;
  for (int trial = 0; trial < 20; ++trial) {
    // A camera on a rig looking at a tag 1-2 m ahead on a body.
    const Pose T_map_rig(test::RandomQuaternion(rng), Eigen::Vector3d(n(rng), n(rng), n(rng)));
    const Pose T_rig_cam(Eigen::Quaterniond(Eigen::AngleAxisd(0.2 * n(rng), test::RandomUnit(rng))),
                         0.1 * Eigen::Vector3d(n(rng), n(rng), n(rng)));
    const Pose T_map_cam = T_map_rig * T_rig_cam;
    const Pose T_cam_tag(
        Eigen::Quaterniond(Eigen::AngleAxisd(M_PI + 0.3 * n(rng), Eigen::Vector3d::UnitX())) *
            Eigen::Quaterniond(Eigen::AngleAxisd(0.3 * n(rng), Eigen::Vector3d::UnitZ())),
        Eigen::Vector3d(0.3 * n(rng), 0.3 * n(rng), 1.5 + 0.3 * n(rng)));
    const Pose T_map_body(test::RandomQuaternion(rng), Eigen::Vector3d(n(rng), n(rng), n(rng)));
    const Pose T_body_tag = T_map_body.Inverse() * T_map_cam * T_cam_tag;
    std::array<Eigen::Vector2d, 4> uv;
    bool visible = true;
    for (int k = 0; k < 4; ++k) {
      visible = visible && cam.Project(T_cam_tag * TagCornerFactor::Corner(k, l), &uv[k]);
    }
    ASSERT_TRUE(visible);
    double a[7], b[7], c[7], d[7];
    PoseArray(T_map_rig, a);
    PoseArray(T_map_body, b);
    PoseArray(T_body_tag, c);
    PoseArray(T_rig_cam, d);
    TagCornerFactor f(&cam, l, uv, 0.5);
    const double* blocks[4] = {a, b, c, d};
    double r[8];
    ASSERT_TRUE(f.Evaluate(blocks, r, nullptr));
    for (double v : r) EXPECT_NEAR(v, 0, 1e-9);
    std::array<Eigen::Vector2d, 4> shifted = uv;
    shifted[2] += Eigen::Vector2d(1.0, -2.0);
    TagCornerFactor g(&cam, l, shifted, 0.5);
    ASSERT_TRUE(g.Evaluate(blocks, r, nullptr));
    EXPECT_NEAR(r[4], -2.0, 1e-9);
    EXPECT_NEAR(r[5], 4.0, 1e-9);
    EXPECT_LT(test::TangentJacobianError(f, {a, b, c, d}, {&pm, &pm, &pm, &pm}), 1e-6);
    ++checked;
  }
  EXPECT_EQ(checked, 20);
  // The tag behind the camera: the evaluation fails instead of returning garbage.
  double a[7], b[7], c[7], d[7];
  PoseArray(Pose(), a);
  PoseArray(Pose(), b);
  PoseArray(Pose(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, -1.5)), c);
  PoseArray(Pose(), d);
  std::array<Eigen::Vector2d, 4> uv;
  uv.fill(Eigen::Vector2d::Zero());
  TagCornerFactor f(&cam, l, uv, 1.0);
  const double* blocks[4] = {a, b, c, d};
  double r[8];
  EXPECT_FALSE(f.Evaluate(blocks, r, nullptr));
}

}  // namespace
}  // namespace tunnelsam

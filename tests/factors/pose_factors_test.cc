// The pose prior, relative pose, tag distance and tag coordinate factors (issue 7): zero at
// consistent values, the value of a known offset (sigma scaling, [rotation, translation]
// order), and tangent-space Jacobians against central differences on random poses.
#include <gtest/gtest.h>

#include <random>

#include "core/geometry/manifolds.h"
#include "factors/pose_prior_factor.h"
#include "factors/relative_pose_factor.h"
#include "factors/tag_coordinate_factor.h"
#include "factors/tag_distance_factor.h"
#include "tests/test_util.h"

namespace tunnelsam {
namespace {

void Arr(const Pose& T, double* x) {
  for (int i = 0; i < 3; ++i) x[i] = T.p[i];
  x[3] = T.q.x(), x[4] = T.q.y(), x[5] = T.q.z(), x[6] = T.q.w();
}

Pose RandomPose(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0, 1);
  return Pose(test::RandomQuaternion(rng), Eigen::Vector3d(n(rng), n(rng), n(rng)));
}

TEST(PoseFactors, PriorAndRelative) {
  std::mt19937_64 rng(5);
  PoseManifold pm;
  for (int trial = 0; trial < 20; ++trial) {
    const Pose A = RandomPose(rng), B = RandomPose(rng);
    double a[7], b[7];
    Arr(A, a);
    Arr(B, b);
    const Matrix6d S =
        PosePriorFactor::SqrtInformation(Eigen::Vector3d(10, 20, 30), Eigen::Vector3d(1, 2, 4));
    std::unique_ptr<ceres::CostFunction> prior(PosePriorFactor::Create(A, S));
    std::unique_ptr<ceres::CostFunction> rel(RelativePoseFactor::Create(A.Inverse() * B, S));
    double r[6];
    const double* xa[1] = {a};
    const double* xab[2] = {a, b};
    ASSERT_TRUE(prior->Evaluate(xa, r, nullptr));
    for (double v : r) EXPECT_NEAR(v, 0, 1e-9);
    ASSERT_TRUE(rel->Evaluate(xab, r, nullptr));
    for (double v : r) EXPECT_NEAR(v, 0, 1e-9);
    // A translation of 0.3 along the prior's own x axis: r = [0 0 0, 0.3/sigma_x 0 0].
    double a2[7];
    Arr(Pose(A.q, A.p + A.q * Eigen::Vector3d(0.3, 0, 0)), a2);
    const double* xa2[1] = {a2};
    ASSERT_TRUE(prior->Evaluate(xa2, r, nullptr));
    EXPECT_NEAR(r[3], 0.3 / 1.0, 1e-9);
    for (int i : {0, 1, 2, 4, 5}) EXPECT_NEAR(r[i], 0, 1e-9);
    // A rotation of 0.01 rad about the body z axis: r[2] = 0.01 / sigma_rz.
    Arr(Pose(A.q * Eigen::Quaterniond(Eigen::AngleAxisd(0.01, Eigen::Vector3d::UnitZ())), A.p), a2);
    ASSERT_TRUE(prior->Evaluate(xa2, r, nullptr));
    EXPECT_NEAR(r[2], 0.01 / 30, 1e-9);
    // Jacobians away from the zero (perturbed values).
    Arr(RandomPose(rng), b);
    EXPECT_LT(test::TangentJacobianError(*prior, {b}, {&pm}), 1e-6);
    EXPECT_LT(test::TangentJacobianError(*rel, {a, b}, {&pm, &pm}), 1e-6);
  }
}

TEST(PoseFactors, TagDistanceAndCoordinate) {
  std::mt19937_64 rng(7);
  PoseManifold pm;
  for (int trial = 0; trial < 20; ++trial) {
    const Pose B1 = RandomPose(rng), T1 = RandomPose(rng), B2 = RandomPose(rng),
               T2 = RandomPose(rng);
    const Eigen::Vector3d c1(0.1, -0.1, 0), c2(-0.1, 0.1, 0);
    const Eigen::Vector3d X1 = B1 * (T1 * c1), X2 = B2 * (T2 * c2);
    double b1[7], t1[7], b2[7], t2[7];
    Arr(B1, b1);
    Arr(T1, t1);
    Arr(B2, b2);
    Arr(T2, t2);
    // Four distinct blocks, then the same body for both tags (three blocks).
    std::unique_ptr<ceres::CostFunction> d4(
        TagDistanceFactor::Create(c1, c2, (X1 - X2).norm() + 0.02, 0.01, {0, 1, 2, 3}, 4));
    double r;
    const double* x4[4] = {b1, t1, b2, t2};
    ASSERT_TRUE(d4->Evaluate(x4, &r, nullptr));
    EXPECT_NEAR(r, -2.0, 1e-9);
    EXPECT_LT(test::TangentJacobianError(*d4, {b1, t1, b2, t2}, {&pm, &pm, &pm, &pm}), 1e-6);
    const Eigen::Vector3d X2same = B1 * (T2 * c2);
    std::unique_ptr<ceres::CostFunction> d3(
        TagDistanceFactor::Create(c1, c2, (X1 - X2same).norm(), 0.01, {0, 1, 0, 2}, 3));
    const double* x3[3] = {b1, t1, t2};
    ASSERT_TRUE(d3->Evaluate(x3, &r, nullptr));
    EXPECT_NEAR(r, 0, 1e-9);
    // Two points on one rigid body: their distance does not depend on the body's pose.
    double J[3][7], rr;
    double* jp[3] = {J[0], J[1], J[2]};
    ASSERT_TRUE(d3->Evaluate(x3, &rr, jp));
    Eigen::Matrix<double, 7, 6, Eigen::RowMajor> P;
    pm.PlusJacobian(b1, P.data());
    const Eigen::Matrix<double, 1, 6> Jt = Eigen::Map<Eigen::Matrix<double, 1, 7>>(J[0]) * P;
    EXPECT_LT(Jt.norm(), 1e-8);
    const Eigen::Vector3d n = test::RandomUnit(rng);
    std::unique_ptr<ceres::CostFunction> co(
        TagCoordinateFactor::Create(c1, 2 * n, n.dot(X1) - 0.005, 0.01));
    const double* x2[2] = {b1, t1};
    ASSERT_TRUE(co->Evaluate(x2, &r, nullptr));
    EXPECT_NEAR(r, 0.5, 1e-9);
    EXPECT_LT(test::TangentJacobianError(*co, {b1, t1}, {&pm, &pm}), 1e-6);
  }
}

}  // namespace
}  // namespace tunnelsam

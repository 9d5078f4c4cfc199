#include "core/geometry/manifolds.h"

#include <ceres/manifold_test_utils.h>
#include <gtest/gtest.h>

#include "core/geometry/s2.h"
#include "core/geometry/so3.h"
#include "tests/test_util.h"

namespace tunnelsam {
namespace {

// Points where the invariants are checked: identity, 1e-8 from identity, within 1e-6 of
// pi, and seeded random ones.
std::vector<Eigen::Quaterniond> TestRotations() {
  std::vector<Eigen::Quaterniond> q = {
      Eigen::Quaterniond::Identity(), so3::ExpQuat(Eigen::Vector3d(1e-8, -1e-8, 0.5e-8)),
      so3::ExpQuat<double>((M_PI - 1e-6) * Eigen::Vector3d(0.2, -0.9, 0.4).normalized())};
  std::mt19937_64 rng(1234);
  for (int i = 0; i < 10; ++i) q.push_back(test::RandomQuaternion(rng));
  return q;
}

using namespace ceres;  // EXPECT_THAT_MANIFOLD_INVARIANTS_HOLD names ceres:: matchers unqualified

constexpr double kTol = 1e-9;

TEST(RotationManifold, Invariants) {
  RotationManifold m;
  std::mt19937_64 rng(1);
  std::normal_distribution<double> n(0, 0.5);
  for (const Eigen::Quaterniond& qx : TestRotations()) {
    const Eigen::Quaterniond qy = test::RandomQuaternion(rng);
    ceres::Vector x = Eigen::Map<const Eigen::Vector4d>(qx.coeffs().data());
    ceres::Vector y = Eigen::Map<const Eigen::Vector4d>(qy.coeffs().data());
    ceres::Vector delta(3);
    delta << n(rng), n(rng), n(rng);
    { EXPECT_THAT_MANIFOLD_INVARIANTS_HOLD(m, x, delta, y, kTol); }
    // y within 1e-6 of pi from x.
    const Eigen::Quaterniond qz =
        qx * so3::ExpQuat<double>((M_PI - 1e-6) * Eigen::Vector3d(1, 0, 0));
    ceres::Vector z = Eigen::Map<const Eigen::Vector4d>(qz.coeffs().data());
    { EXPECT_THAT_MANIFOLD_INVARIANTS_HOLD(m, x, delta, z, kTol); }
  }
}

TEST(RotationManifold, PlusIsRightPerturbation) {
  RotationManifold m;
  const Eigen::Quaterniond q = so3::ExpQuat(Eigen::Vector3d(0.3, 0.1, -0.4));
  const Eigen::Vector3d d(0.01, -0.02, 0.03);
  Eigen::Quaterniond out;
  m.Plus(q.coeffs().data(), d.data(), out.coeffs().data());
  EXPECT_LT(out.angularDistance(q * so3::ExpQuat(d)), 1e-15);
}

TEST(PoseManifold, Invariants) {
  PoseManifold m;
  std::mt19937_64 rng(2);
  std::normal_distribution<double> n(0, 0.5);
  for (const Eigen::Quaterniond& qx : TestRotations()) {
    ceres::Vector x(7), y(7), delta(6);
    x << n(rng), n(rng), n(rng), qx.coeffs();
    const Eigen::Quaterniond qy = test::RandomQuaternion(rng);
    y << n(rng), n(rng), n(rng), qy.coeffs();
    for (int i = 0; i < 6; ++i) delta[i] = n(rng);
    { EXPECT_THAT_MANIFOLD_INVARIANTS_HOLD(m, x, delta, y, kTol); }
  }
}

TEST(PoseManifold, PlusIsBodyFrame) {
  PoseManifold m;
  const Eigen::Quaterniond q = so3::ExpQuat(Eigen::Vector3d(0, 0, M_PI / 2));
  double x[7] = {1, 2, 3, q.x(), q.y(), q.z(), q.w()};
  const double d[6] = {0, 0, 0, 1, 0, 0};  // one metre along body x = world y
  double out[7];
  m.Plus(x, d, out);
  EXPECT_NEAR(out[0], 1, 1e-15);
  EXPECT_NEAR(out[1], 3, 1e-15);
  EXPECT_NEAR(out[2], 3, 1e-15);
}

TEST(UnitVectorManifold, Invariants) {
  UnitVectorManifold m;
  std::mt19937_64 rng(3);
  std::normal_distribution<double> n(0, 0.5);
  std::vector<Eigen::Vector3d> xs = {Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitZ(),
                                     Eigen::Vector3d(1, 1e-8, 0).normalized()};
  for (int i = 0; i < 10; ++i) xs.push_back(test::RandomUnit(rng));
  for (const Eigen::Vector3d& xv : xs) {
    ceres::Vector x = xv, y = test::RandomUnit(rng), delta(2);
    delta << n(rng), n(rng);
    { EXPECT_THAT_MANIFOLD_INVARIANTS_HOLD(m, x, delta, y, kTol); }
    // Near-identical and within 1e-6 rad of antipodal.
    const Eigen::Vector3d perp = s2::TangentBasis(xv).col(0);
    ceres::Vector y2 = (xv + 1e-8 * perp).normalized();
    { EXPECT_THAT_MANIFOLD_INVARIANTS_HOLD(m, x, delta, y2, kTol); }
    ceres::Vector y3 = Eigen::AngleAxisd(M_PI - 1e-6, xv.cross(perp)) * xv;
    { EXPECT_THAT_MANIFOLD_INVARIANTS_HOLD(m, x, delta, y3, kTol); }
  }
}

}  // namespace
}  // namespace tunnelsam

#include <gtest/gtest.h>

#include "core/geometry/s2.h"
#include "core/geometry/se3.h"
#include "core/geometry/so3.h"
#include "tests/test_util.h"

namespace tunnelsam {
namespace {

using test::NumericJacobian;

// Rotation vectors to test at: zero, tiny, moderate, near pi, and seeded random ones.
std::vector<Eigen::Vector3d> TestRotationVectors() {
  std::vector<Eigen::Vector3d> v = {Eigen::Vector3d::Zero(),
                                    Eigen::Vector3d(1e-8, -2e-8, 5e-9),
                                    Eigen::Vector3d(1e-5, 0, 0),
                                    Eigen::Vector3d(0.3, -0.2, 0.9),
                                    (M_PI - 1e-6) * Eigen::Vector3d(1, 2, 3).normalized(),
                                    (M_PI - 1e-3) * Eigen::Vector3d(-1, 0.5, 0.2).normalized()};
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> a(0, M_PI - 1e-3);
  for (int i = 0; i < 20; ++i) v.push_back(a(rng) * test::RandomUnit(rng));
  return v;
}

TEST(So3, HatVee) {
  const Eigen::Vector3d a(1, 2, 3), b(-0.5, 0.25, 4);
  EXPECT_TRUE(so3::Hat(a) * b == a.cross(b));
  EXPECT_TRUE(so3::Vee(so3::Hat(a)) == a);
}

TEST(So3, ExpLogRoundTrip) {
  for (const Eigen::Vector3d& phi : TestRotationVectors()) {
    const Eigen::Matrix3d R = so3::Exp(phi);
    EXPECT_NEAR((R.transpose() * R - Eigen::Matrix3d::Identity()).norm(), 0, 1e-14);
    EXPECT_NEAR(R.determinant(), 1, 1e-14);
    // Near pi the matrix log loses digits (the axis sign is ill-conditioned): 1e-6 rad there.
    const double tol = phi.norm() > 3.1 ? 2e-6 : 1e-12;
    EXPECT_LT((so3::Log(R) - phi).norm(), tol) << phi.transpose();
    EXPECT_LT((so3::LogQuat(so3::ExpQuat(phi)) - phi).norm(), 1e-12) << phi.transpose();
    // Against Eigen's AngleAxis.
    if (phi.norm() > 0) {
      EXPECT_LT((R - Eigen::AngleAxisd(phi.norm(), phi.normalized()).toRotationMatrix()).norm(),
                1e-14);
    }
  }
}

TEST(So3, LogIsShortest) {
  const Eigen::Quaterniond q = so3::ExpQuat(Eigen::Vector3d(0.1, 0.2, 0.3));
  Eigen::Quaterniond neg(-q.w(), -q.x(), -q.y(), -q.z());
  EXPECT_LT((so3::LogQuat(neg) - Eigen::Vector3d(0.1, 0.2, 0.3)).norm(), 1e-14);
  // Sign-keeping variant gives the 2 pi - angle rotation about the opposite axis.
  EXPECT_NEAR(so3::LogQuat(neg, false).norm(), 2 * M_PI - Eigen::Vector3d(0.1, 0.2, 0.3).norm(),
              1e-12);
}

TEST(So3, JacobiansAgainstCentralDifferences) {
  for (const Eigen::Vector3d& phi : TestRotationVectors()) {
    if (phi.norm() > M_PI - 1e-2) continue;  // finite differences would cross the cut
    // Jr: Log(Exp(phi)^T Exp(phi + d)) ~= Jr d.
    auto fr = [&](const Eigen::VectorXd& d) -> Eigen::VectorXd {
      return so3::Log<double>(so3::Exp<double>(phi).transpose() * so3::Exp<double>(phi + d));
    };
    auto fl = [&](const Eigen::VectorXd& d) -> Eigen::VectorXd {
      return so3::Log<double>(so3::Exp<double>(phi + d) * so3::Exp<double>(phi).transpose());
    };
    const Eigen::VectorXd zero = Eigen::VectorXd::Zero(3);
    EXPECT_LT((NumericJacobian(fr, zero) - so3::RightJacobian(phi)).norm(), 1e-8)
        << phi.transpose();
    EXPECT_LT((NumericJacobian(fl, zero) - so3::LeftJacobian(phi)).norm(), 1e-8) << phi.transpose();
    EXPECT_LT(
        (so3::RightJacobianInverse(phi) * so3::RightJacobian(phi) - Eigen::Matrix3d::Identity())
            .norm(),
        1e-10);
    EXPECT_LT((so3::LeftJacobianInverse(phi) * so3::LeftJacobian(phi) - Eigen::Matrix3d::Identity())
                  .norm(),
              1e-10);
  }
}

TEST(So3, InverseJacobianFiniteAtPi) {
  const Eigen::Vector3d phi = M_PI * Eigen::Vector3d(0, 0, 1);
  const Eigen::Matrix3d Ji = so3::RightJacobianInverse(phi);
  EXPECT_TRUE(Ji.allFinite());
  EXPECT_LT((Ji * so3::RightJacobian(phi) - Eigen::Matrix3d::Identity()).norm(), 1e-12);
}

TEST(So3, RollPitchYawRoundTrip) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> a(-1.5, 1.5);
  for (int i = 0; i < 50; ++i) {
    const Eigen::Vector3d rpy(2 * a(rng), a(rng), 2 * a(rng));
    EXPECT_LT((so3::ToRollPitchYaw(so3::FromRollPitchYaw(rpy)) - rpy).norm(), 1e-12);
  }
  // Yaw about +z: x axis turns towards +y.
  EXPECT_LT((so3::FromRollPitchYaw({0, 0, M_PI / 2}) * Eigen::Vector3d::UnitX() -
             Eigen::Vector3d::UnitY())
                .norm(),
            1e-15);
}

std::vector<Vector6d> TestTwists() {
  std::vector<Vector6d> out;
  for (const Eigen::Vector3d& phi : TestRotationVectors()) {
    Vector6d xi;
    xi << phi, Eigen::Vector3d(0.5, -1.0, 2.0) * (1 + phi.norm());
    out.push_back(xi);
  }
  return out;
}

TEST(Se3, ExpLogRoundTripAndGroup) {
  for (const Vector6d& xi : TestTwists()) {
    const Pose T = se3::Exp(xi);
    const double tol = xi.head<3>().norm() > 3.1 ? 2e-5 : 1e-10;
    EXPECT_LT((se3::Log(T) - xi).norm(), tol) << xi.transpose();
    const Pose I = T * T.Inverse();
    EXPECT_LT(I.p.norm(), 1e-12);
    EXPECT_NEAR(std::abs(I.q.w()), 1, 1e-12);
    // Pure translation: Exp is the identity rotation plus rho.
  }
  Vector6d t;
  t << 0, 0, 0, 1, 2, 3;
  EXPECT_LT((se3::Exp(t).p - Eigen::Vector3d(1, 2, 3)).norm(), 1e-15);
}

TEST(Se3, AdjointMapsTwists) {
  std::mt19937_64 rng(5);
  const Pose T(test::RandomQuaternion(rng), Eigen::Vector3d(1, -2, 0.5));
  Vector6d xi;
  xi << 0.1, -0.2, 0.3, 0.4, 0.5, -0.6;
  const Pose lhs = T * se3::Exp(xi) * T.Inverse();
  const Pose rhs = se3::Exp(se3::Adjoint(T) * xi);
  EXPECT_LT((lhs.p - rhs.p).norm(), 1e-12);
  EXPECT_LT(lhs.q.angularDistance(rhs.q), 1e-12);
}

TEST(Se3, JacobiansAgainstCentralDifferences) {
  for (const Vector6d& xi : TestTwists()) {
    if (xi.head<3>().norm() > M_PI - 1e-2) continue;
    auto fr = [&](const Eigen::VectorXd& d) -> Eigen::VectorXd {
      return se3::Log(se3::Exp(xi).Inverse() * se3::Exp(xi + Vector6d(d)));
    };
    auto fl = [&](const Eigen::VectorXd& d) -> Eigen::VectorXd {
      return se3::Log(se3::Exp(xi + Vector6d(d)) * se3::Exp(xi).Inverse());
    };
    const Eigen::VectorXd zero = Eigen::VectorXd::Zero(6);
    EXPECT_LT((NumericJacobian(fr, zero) - se3::RightJacobian(xi)).norm(), 1e-7) << xi.transpose();
    EXPECT_LT((NumericJacobian(fl, zero) - se3::LeftJacobian(xi)).norm(), 1e-7) << xi.transpose();
    EXPECT_LT((se3::LeftJacobianInverse(xi) * se3::LeftJacobian(xi) - Matrix6d::Identity()).norm(),
              1e-9);
    EXPECT_LT(
        (se3::RightJacobianInverse(xi) * se3::RightJacobian(xi) - Matrix6d::Identity()).norm(),
        1e-9);
  }
}

TEST(S2, TangentBasisOrthonormal) {
  std::mt19937_64 rng(7);
  std::vector<Eigen::Vector3d> xs = {Eigen::Vector3d::UnitX(), -Eigen::Vector3d::UnitZ(),
                                     Eigen::Vector3d(1, 1, 1).normalized()};
  for (int i = 0; i < 30; ++i) xs.push_back(test::RandomUnit(rng));
  for (const auto& x : xs) {
    const Eigen::Matrix<double, 3, 2> B = s2::TangentBasis(x);
    EXPECT_LT((B.transpose() * B - Eigen::Matrix2d::Identity()).norm(), 1e-14);
    EXPECT_LT((B.transpose() * x).norm(), 1e-14);
    EXPECT_GT(B.col(0).cross(B.col(1)).dot(x) * B.col(0).cross(B.col(1)).dot(x), 1 - 1e-12);
  }
}

TEST(S2, ExpLogRoundTrip) {
  std::mt19937_64 rng(9);
  for (int i = 0; i < 50; ++i) {
    const Eigen::Vector3d x = test::RandomUnit(rng), y = test::RandomUnit(rng);
    const Eigen::Vector3d v = s2::Log(x, y);
    EXPECT_NEAR(v.dot(x), 0, 1e-14);
    EXPECT_NEAR(v.norm(), s2::Angle(x, y), 1e-14);
    EXPECT_LT((s2::Exp(x, v) - y).norm(), 1e-13);
  }
  // Near-antipodal and near-identical pairs.
  const Eigen::Vector3d x = Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d y = Eigen::Vector3d(1e-7, 0, -1).normalized();
  EXPECT_LT((s2::Exp(x, s2::Log(x, y)) - y).norm(), 1e-9);
  const Eigen::Vector3d z = Eigen::Vector3d(1e-9, 0, 1).normalized();
  EXPECT_LT((s2::Exp(x, s2::Log(x, z)) - z).norm(), 1e-15);
}

TEST(S2, RotationBetween) {
  std::mt19937_64 rng(11);
  for (int i = 0; i < 30; ++i) {
    const Eigen::Vector3d a = test::RandomUnit(rng), b = test::RandomUnit(rng);
    EXPECT_LT((s2::RotationBetween(a, b) * a - b).norm(), 1e-13);
  }
  const Eigen::Vector3d a = Eigen::Vector3d::UnitX();
  EXPECT_LT((s2::RotationBetween(a, -a) * a + a).norm(), 1e-12);
}

}  // namespace
}  // namespace tunnelsam

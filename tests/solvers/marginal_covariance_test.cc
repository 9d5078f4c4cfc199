// MarginalCovariance: exact marginals of a small linear problem whose other blocks are
// stiff (the regulariser must not add information scaled by them), agreement with
// ceres::Covariance on poses (tangent spaces of a manifold, a robust loss, constant
// blocks), finite and huge variances along a free gauge instead of a failure, and the
// caller's errors.
#include "solvers/marginal_covariance.h"

#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <array>
#include <cmath>
#include <cstdlib>
#include <vector>

#include "core/geometry/manifolds.h"
#include "core/geometry/se3.h"
#include "factors/pose_prior_factor.h"
#include "factors/relative_pose_factor.h"

namespace tunnelsam {
namespace {

// r = (x - x0) / sigma on a 1-D block.
struct Prior {
  double x0, sigma;
  template <typename T>
  bool operator()(const T* x, T* r) const {
    r[0] = (x[0] - T(x0)) / T(sigma);
    return true;
  }
  static ceres::CostFunction* Create(double x0, double sigma) {
    return new ceres::AutoDiffCostFunction<Prior, 1, 1>(new Prior{x0, sigma});
  }
};

// r = (b - a - d) / sigma between two 1-D blocks.
struct Between {
  double d, sigma;
  template <typename T>
  bool operator()(const T* a, const T* b, T* r) const {
    r[0] = (b[0] - a[0] - T(d)) / T(sigma);
    return true;
  }
  static ceres::CostFunction* Create(double d, double sigma) {
    return new ceres::AutoDiffCostFunction<Between, 1, 1, 1>(new Between{d, sigma});
  }
};

TEST(MarginalCovariance, ExactNextToStiffBlocks) {
  // x: prior sigma 1 m; z: 0.1 m from x; y: a stiff prior (sigma 1e-5, information 1e10)
  // unrelated to both, like the window's zero-velocity and gauge rows.
  double x = 0.3, y = -2, z = 1.1;
  ceres::Problem p;
  p.AddResidualBlock(Prior::Create(0, 1.0), nullptr, &x);
  p.AddResidualBlock(Between::Create(1, 0.1), nullptr, &x, &z);
  p.AddResidualBlock(Prior::Create(-2, 1e-5), nullptr, &y);
  Eigen::MatrixXd c;
  ASSERT_TRUE(MarginalCovariance(&p, &x, &c).ok());
  ASSERT_EQ(c.rows(), 1);
  EXPECT_NEAR(c(0, 0), 1.0, 1e-6);  // a regulariser of 1e-9 x 1e10 made it 1/11
  ASSERT_TRUE(MarginalCovariance(&p, &z, &c).ok());
  EXPECT_NEAR(c(0, 0), 1.01, 1e-6);
  ASSERT_TRUE(MarginalCovariance(&p, &y, &c).ok());
  EXPECT_NEAR(c(0, 0), 1e-10, 1e-15);
}

// r = A a + B b - c (3-D blocks), a linear residual with random coupling.
struct Linear3 {
  Eigen::Matrix3d A, B;
  Eigen::Vector3d c;
  template <typename T>
  bool operator()(const T* a, const T* b, T* r) const {
    for (int i = 0; i < 3; ++i) {
      r[i] = T(-c[i]);
      for (int j = 0; j < 3; ++j) r[i] += T(A(i, j)) * a[j] + T(B(i, j)) * b[j];
    }
    return true;
  }
};

TEST(MarginalCovariance, JointMarginalsMatchTheDenseInverse) {
  // A chain of six 3-D blocks with random couplings and two priors; the wanted blocks are
  // asked for out of the problem's order.
  std::srand(7);
  std::vector<Eigen::Vector3d> x(6, Eigen::Vector3d::Zero());
  ceres::Problem p;
  Eigen::MatrixXd Jd = Eigen::MatrixXd::Zero(3 * 7, 18);
  int row = 0;
  auto add = [&](int i, int j) {
    auto* f = new Linear3{Eigen::Matrix3d::Random() * 3, Eigen::Matrix3d::Random() * 3,
                          Eigen::Vector3d::Random()};
    Jd.block(row, 3 * i, 3, 3) += f->A;
    Jd.block(row, 3 * j, 3, 3) += f->B;
    row += 3;
    p.AddResidualBlock(new ceres::AutoDiffCostFunction<Linear3, 3, 3, 3>(f), nullptr, x[i].data(),
                       x[j].data());
  };
  for (int i = 0; i + 1 < 6; ++i) add(i, i + 1);
  add(0, 3);
  add(5, 2);
  const Eigen::MatrixXd Cd = (Jd.transpose() * Jd).inverse();
  MarginalCovariances m;
  ASSERT_TRUE(ComputeMarginalCovariances(&p, {x[4].data(), x[1].data(), x[5].data()}, &m).ok());
  ASSERT_EQ(m.covariance.size(), 3u);
  const int want[3] = {4, 1, 5};
  for (int k = 0; k < 3; ++k) {
    const Eigen::Matrix3d ref = Cd.block(3 * want[k], 3 * want[k], 3, 3);
    EXPECT_LT((m.covariance[k] - ref).norm(), 1e-6 * ref.norm()) << "block " << want[k];
  }
  EXPECT_EQ(m.weak_directions, 0);
  EXPECT_TRUE(m.weak_blocks.empty());
  EXPECT_GT(m.weakest_pivot, 1e-3);
}

// r = sum_i A_i x_i - c over any number of 3-D blocks, like a marginalisation prior.
class LinearDense final : public ceres::CostFunction {
 public:
  LinearDense(int rows, int blocks) : A_(Eigen::MatrixXd::Random(rows, 3 * blocks)) {
    set_num_residuals(rows);
    for (int i = 0; i < blocks; ++i) mutable_parameter_block_sizes()->push_back(3);
  }
  const Eigen::MatrixXd& A() const { return A_; }
  bool Evaluate(double const* const* x, double* r, double** jac) const override {
    Eigen::Map<Eigen::VectorXd> res(r, num_residuals());
    res.setConstant(-0.5);
    for (int i = 0; i < A_.cols() / 3; ++i) {
      res += A_.middleCols(3 * i, 3) * Eigen::Map<const Eigen::Vector3d>(x[i]);
      if (jac && jac[i]) {
        Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>>(
            jac[i], num_residuals(), 3) = A_.middleCols(3 * i, 3);
      }
    }
    return true;
  }

 private:
  Eigen::MatrixXd A_;
};

TEST(MarginalCovariance, DenseResidualBlocksBothFactorisations) {
  // A chain of 3-D blocks with a dense 40-row residual over eight of them (like the window's
  // marginalisation prior: 36 block pairs from one residual block), once below and once above
  // the size where the factorisation turns sparse.
  for (int n : {40, 240}) {
    std::srand(11);
    std::vector<Eigen::Vector3d> x(n, Eigen::Vector3d::Zero());
    ceres::Problem p;
    Eigen::MatrixXd Jd = Eigen::MatrixXd::Zero(3 * n + 40, 3 * n);  // the rows, densely
    int row = 0;
    for (int i = 0; i + 1 < n; ++i) {
      // Well-conditioned links (a random product chain would make the far end's
      // covariance grow exponentially).
      const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
      auto* f = new Linear3{3 * I + 0.5 * Eigen::Matrix3d::Random(),
                            -3 * I + 0.5 * Eigen::Matrix3d::Random(), Eigen::Vector3d::Random()};
      Jd.block(row, 3 * i, 3, 3) += f->A;
      Jd.block(row, 3 * i + 3, 3, 3) += f->B;
      row += 3;
      p.AddResidualBlock(new ceres::AutoDiffCostFunction<Linear3, 3, 3, 3>(f), nullptr, x[i].data(),
                         x[i + 1].data());
    }
    auto* anchor = new LinearDense(3, 1);  // fixes the chain's gauge
    p.AddResidualBlock(anchor, nullptr, x[0].data());
    Jd.block(row, 0, 3, 3) = anchor->A();
    row += 3;
    auto* dense = new LinearDense(40, 8);
    std::vector<double*> on;
    for (int k = 0; k < 8; ++k) {
      const int b = (k * n) / 8;
      on.push_back(x[b].data());
      Jd.block(row, 3 * b, 40, 3) += dense->A().middleCols(3 * k, 3);
    }
    p.AddResidualBlock(dense, nullptr, on);
    const Eigen::MatrixXd Cd = (Jd.transpose() * Jd).inverse();
    MarginalCovariances m;
    ASSERT_TRUE(ComputeMarginalCovariances(&p, {x[n - 1].data(), x[n / 2 + 1].data()}, &m).ok());
    ASSERT_EQ(m.covariance.size(), 2u);
    const int want[2] = {n - 1, n / 2 + 1};
    for (int k = 0; k < 2; ++k) {
      const Eigen::Matrix3d ref = Cd.block(3 * want[k], 3 * want[k], 3, 3);
      EXPECT_LT((m.covariance[k] - ref).norm(), 1e-6 * ref.norm()) << n << " block " << want[k];
    }
    EXPECT_EQ(m.weak_directions, 0) << n;
  }
}

TEST(MarginalCovariance, PosesWithRobustLossMatchCeresCovariance) {
  // A loop of five poses (PoseManifold: 7 ambient, 6 tangent) with relative-pose factors off
  // their current values, two under a Cauchy loss in its non-linear range, a prior on the
  // first and a constant sixth pose tied to the last: both sides evaluate the Jacobians in
  // the tangent spaces with the loss applied, so the marginals agree to rounding.
  std::srand(3);
  PoseManifold manifold;
  std::vector<std::array<double, 7>> x(6);
  for (size_t i = 0; i < x.size(); ++i) {
    Pose T;
    T.p = Eigen::Vector3d(1.0 * i, 0.2 * std::sin(i), 0.1 * i);
    T.q = Eigen::Quaterniond(Eigen::AngleAxisd(0.3 * i, Eigen::Vector3d::UnitZ()) *
                             Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitX()));
    PoseToBlock(T, x[i].data());
  }
  ceres::Problem::Options po;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem p(po);
  auto noisy = [](const Pose& T) {
    Pose d;
    d.p = T.p + 0.05 * Eigen::Vector3d::Random();
    d.q = T.q * Eigen::Quaterniond(Eigen::AngleAxisd(0.05, Eigen::Vector3d::Random().normalized()));
    return d;
  };
  const Matrix6d S = PosePriorFactor::SqrtInformation(Eigen::Vector3d::Constant(0.02),
                                                      Eigen::Vector3d::Constant(0.05));
  for (size_t i = 0; i < x.size(); ++i) {
    const size_t j = (i + 1) % x.size();
    const Pose D = noisy(PoseFromBlock(x[i].data()).Inverse() * PoseFromBlock(x[j].data()));
    p.AddResidualBlock(RelativePoseFactor::Create(D, S),
                       i % 2 ? new ceres::CauchyLoss(1.0) : nullptr, x[i].data(), x[j].data());
  }
  p.AddResidualBlock(PosePriorFactor::Create(noisy(PoseFromBlock(x[0].data())), S), nullptr,
                     x[0].data());
  for (auto& b : x) p.SetManifold(b.data(), &manifold);
  p.SetParameterBlockConstant(x[5].data());

  ceres::Covariance::Options co;
  co.algorithm_type = ceres::DENSE_SVD;
  ceres::Covariance cov(co);
  std::vector<std::pair<const double*, const double*>> pairs;
  for (int i = 0; i < 5; ++i) pairs.emplace_back(x[i].data(), x[i].data());
  ASSERT_TRUE(cov.Compute(pairs, &p));
  MarginalCovariances m;
  ASSERT_TRUE(ComputeMarginalCovariances(&p, {x[3].data(), x[0].data(), x[4].data()}, &m).ok());
  ASSERT_EQ(m.covariance.size(), 3u);
  const int want[3] = {3, 0, 4};
  for (int k = 0; k < 3; ++k) {
    Eigen::Matrix<double, 6, 6, Eigen::RowMajor> ref;
    ASSERT_TRUE(
        cov.GetCovarianceBlockInTangentSpace(x[want[k]].data(), x[want[k]].data(), ref.data()));
    EXPECT_LT((m.covariance[k] - Eigen::MatrixXd(ref)).norm(), 1e-7 * ref.norm())
        << "pose " << want[k];
  }
  EXPECT_EQ(m.weak_directions, 0);
}

TEST(MarginalCovariance, FreeGaugeGivesAHugeFiniteVariance) {
  // Only a relative measurement: a common shift of a and b is unobserved.
  double a = 0, b = 1;
  ceres::Problem p;
  p.AddResidualBlock(Between::Create(1, 0.01), nullptr, &a, &b);
  Eigen::MatrixXd c;
  ASSERT_TRUE(MarginalCovariance(&p, &a, &c).ok());
  EXPECT_TRUE(std::isfinite(c(0, 0)));
  EXPECT_GT(c(0, 0), 1e6);
  // The common shift is one direction nothing determines, named by its pivot.
  MarginalCovariances m;
  ASSERT_TRUE(ComputeMarginalCovariances(&p, {&b}, &m).ok());
  EXPECT_EQ(m.weak_directions, 1);
  ASSERT_EQ(m.weak_blocks.size(), 1u);
  EXPECT_LT(m.weakest_pivot, 1e-6);
  EXPECT_GT(m.covariance[0](0, 0), 1e6);
}

TEST(MarginalCovariance, FreeGaugeAboveTheDenseSize) {
  // The same on a chain of 700 blocks linked with sigma 1 (the sparse factorisations:
  // CHOLMOD's supernodal one, or the simplicial LDL^T where rounding leaves the free
  // direction's pivot <= 0). The regulariser gives the common shift ~700 x 1e-9 of
  // information: a variance ~1.4e6, three orders above the chain's own (700).
  const int n = 700;
  std::vector<double> x(n);
  ceres::Problem p;
  for (int i = 0; i + 1 < n; ++i) {
    x[i + 1] = i + 1;
    p.AddResidualBlock(Between::Create(1, 1.0), nullptr, &x[i], &x[i + 1]);
  }
  MarginalCovariances m;
  ASSERT_TRUE(ComputeMarginalCovariances(&p, {&x[n - 2], &x[n - 1]}, &m).ok());
  EXPECT_EQ(m.weak_directions, 1);
  ASSERT_EQ(m.covariance.size(), 2u);
  EXPECT_TRUE(std::isfinite(m.covariance[1](0, 0)));
  EXPECT_GT(m.covariance[1](0, 0), 1000.0 * n);
  // Anchored at one end instead: the far end's variance is the prior plus n - 1 links, less
  // what the regulariser's 1e-9 per block takes off to first order: sum_i cov(end, i)^2 1e-9
  // = 1e-9 n (n + 1) (2n + 1) / 6 (0.115 here).
  p.AddResidualBlock(Prior::Create(0, 1.0), nullptr, &x[0]);
  ASSERT_TRUE(ComputeMarginalCovariances(&p, {&x[n - 1]}, &m).ok());
  EXPECT_EQ(m.weak_directions, 0);
  EXPECT_NEAR(m.covariance[0](0, 0), n - 1e-9 * n * (n + 1.0) * (2 * n + 1) / 6, 1e-3);
}

// r = x[0], x[1] of a 3-D block: its third coordinate is observed by nothing.
struct FirstTwo {
  template <typename T>
  bool operator()(const T* x, T* r) const {
    r[0] = x[0];
    r[1] = x[1];
    return true;
  }
};

TEST(MarginalCovariance, NamesABlockItsOwnFactorsDoNotPinDown) {
  Eigen::Vector3d x(1, 2, 3);
  double y = 0;
  ceres::Problem p;
  p.AddResidualBlock(new ceres::AutoDiffCostFunction<FirstTwo, 2, 3>(new FirstTwo), nullptr,
                     x.data());
  p.AddResidualBlock(Prior::Create(0, 0.1), nullptr, &y);
  MarginalCovariances m;
  ASSERT_TRUE(ComputeMarginalCovariances(&p, {}, &m).ok());  // nothing wanted: checks only
  EXPECT_TRUE(m.covariance.empty());
  ASSERT_EQ(m.singular_blocks.size(), 1u);
  EXPECT_EQ(m.singular_blocks[0], x.data());
  EXPECT_EQ(m.weak_directions, 1);
}

TEST(MarginalCovariance, RejectsConstantAndForeignBlocks) {
  double a = 0, b = 1, other = 0;
  ceres::Problem p;
  p.AddResidualBlock(Between::Create(1, 0.01), nullptr, &a, &b);
  p.SetParameterBlockConstant(&a);
  Eigen::MatrixXd c;
  EXPECT_FALSE(MarginalCovariance(&p, &a, &c).ok());
  EXPECT_FALSE(MarginalCovariance(&p, &other, &c).ok());
  MarginalCovariances m;
  EXPECT_FALSE(ComputeMarginalCovariances(&p, {&b, &b}, &m).ok());  // twice
  ASSERT_TRUE(MarginalCovariance(&p, &b, &c).ok());  // a held constant: b is anchored
  EXPECT_NEAR(c(0, 0), 1e-4, 1e-10);
}

}  // namespace
}  // namespace tunnelsam

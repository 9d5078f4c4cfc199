// MarginalCovariance: exact marginals of a small linear problem whose other blocks are
// stiff (the regulariser must not add information scaled by them), finite and huge
// variances along a free gauge instead of a failure, and the caller's errors.
#include "solvers/marginal_covariance.h"

#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include <Eigen/Dense>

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

TEST(MarginalCovariance, FreeGaugeGivesAHugeFiniteVariance) {
  // Only a relative measurement: a common shift of a and b is unobserved.
  double a = 0, b = 1;
  ceres::Problem p;
  p.AddResidualBlock(Between::Create(1, 0.01), nullptr, &a, &b);
  Eigen::MatrixXd c;
  ASSERT_TRUE(MarginalCovariance(&p, &a, &c).ok());
  EXPECT_TRUE(std::isfinite(c(0, 0)));
  EXPECT_GT(c(0, 0), 1e6);
}

TEST(MarginalCovariance, RejectsConstantAndForeignBlocks) {
  double a = 0, b = 1, other = 0;
  ceres::Problem p;
  p.AddResidualBlock(Between::Create(1, 0.01), nullptr, &a, &b);
  p.SetParameterBlockConstant(&a);
  Eigen::MatrixXd c;
  EXPECT_FALSE(MarginalCovariance(&p, &a, &c).ok());
  EXPECT_FALSE(MarginalCovariance(&p, &other, &c).ok());
  ASSERT_TRUE(MarginalCovariance(&p, &b, &c).ok());  // a held constant: b is anchored
  EXPECT_NEAR(c(0, 0), 1e-4, 1e-10);
}

}  // namespace
}  // namespace tunnelsam

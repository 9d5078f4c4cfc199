#include "frontends/lidar/watson.h"

#include <gtest/gtest.h>

#include "tests/test_util.h"

namespace tunnelsam::watson {
namespace {

// Plain numeric quadrature on [0, 1] (many midpoints), as an independent reference.
double Midpoint(const std::function<double(double)>& f, int n = 200000) {
  double s = 0;
  for (int i = 0; i < n; ++i) s += f((i + 0.5) / n);
  return s / n;
}

TEST(Watson, KummerAndDAgainstNumericIntegration) {
  for (double k : {-300.0, -40.0, -5.0, -0.3, 0.0, 0.2, 3.0, 25.0, 150.0}) {
    const int n = k > 50 ? 4000000 : 200000;  // the reference's own error ~ (k h)^2 / 6
    const double m = Midpoint([&](double t) { return std::exp(k * t * t); }, n);
    const double m2 = Midpoint([&](double t) { return t * t * std::exp(k * t * t); }, n);
    EXPECT_NEAR(Kummer(k), m, 1e-8 * m) << k;
    EXPECT_NEAR(D(k), m2 / m, 1e-7 * (m2 / m)) << k;
  }
}

TEST(Watson, InverseDIsExact) {
  for (double k : {-1000.0, -200.0, -30.0, -5.0, -1.0, -1e-3, 0.0, 0.5, 4.0, 60.0, 400.0}) {
    EXPECT_NEAR(InverseD(D(k)), k, 1e-8 * std::max(1.0, std::abs(k))) << k;
  }
  // Monotone: larger mean squared cosine, larger concentration.
  double prev = -1e9;
  for (double d = 0.01; d < 0.99; d += 0.01) {
    const double k = InverseD(d);
    EXPECT_GT(k, prev);
    prev = k;
  }
}

TEST(Watson, DensityIntegratesToOneAndModeLikelihoodMatchesEq715) {
  const Eigen::Vector3d mu = Eigen::Vector3d(1, 2, -0.5).normalized();
  for (double k : {-60.0, -8.0, -1.0, 0.0, 4.0, 30.0}) {
    // Integral over S^2 in (theta, phi) about mu: only mu.x = cos(theta) matters.
    const Eigen::Vector3d a = mu.unitOrthogonal();
    const double total = 2 * M_PI * 2 * Midpoint([&](double c) {
                           return Density(c * mu + std::sqrt(1 - c * c) * a, mu, k);
                         });
    EXPECT_NEAR(total, 1.0, 1e-6) << k;
  }
  // Eq. 7.15: the density integrated over the great circle perpendicular to x.
  for (double k : {-60.0, -8.0, -1.0}) {
    for (double c : {0.0, 0.3, 0.9}) {
      const Eigen::Vector3d a = mu.unitOrthogonal();
      const Eigen::Vector3d x = c * mu + std::sqrt(1 - c * c) * a;  // mu.x = c
      const Eigen::Vector3d u1 = x.unitOrthogonal(), u2 = x.cross(u1);
      const double numeric = 2 * M_PI *
                             Midpoint(
                                 [&](double s) {
                                   const double th = M_PI * s;
                                   return Density(std::cos(th) * u1 + std::sin(th) * u2, mu, k);
                                 },
                                 20000);
      EXPECT_NEAR(ModeLikelihood(x, mu, k), numeric, 1e-6 * numeric) << k << " " << c;
    }
    // The axis is the most likely mode of a girdle.
    EXPECT_GT(ModeLikelihood(mu, mu, k),
              ModeLikelihood((mu + 0.3 * mu.unitOrthogonal()).normalized(), mu, k));
  }
}

// Samples from W(mu, k) by rejection on t = mu.x (density of t ~ exp(k t^2) on [-1, 1]).
std::vector<Eigen::Vector3d> Sample(const Eigen::Vector3d& mu, double k, int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1), ph(0, 2 * M_PI);
  const Eigen::Vector3d a = mu.unitOrthogonal(), b = mu.cross(a);
  std::vector<Eigen::Vector3d> out;
  while (static_cast<int>(out.size()) < n) {
    const double t = u(rng);
    const double accept = k < 0 ? std::exp(k * t * t) : std::exp(k * (t * t - 1));
    if (0.5 * (u(rng) + 1) > accept) continue;
    const double p = ph(rng), r = std::sqrt(1 - t * t);
    out.push_back(t * mu + r * (std::cos(p) * a + std::sin(p) * b));
  }
  return out;
}

TEST(Watson, MaximumLikelihoodFitRecoversGirdleBipolarAndUniform) {
  const Eigen::Vector3d mu = Eigen::Vector3d(0.3, -0.8, 0.5).normalized();
  {
    const Fit f = FitMaximumLikelihood(Sample(mu, -40, 20000, 1));
    EXPECT_EQ(f.shape, Shape::kGirdle);
    EXPECT_GT(std::abs(f.mode.dot(mu)), std::cos(0.5 * M_PI / 180));
    EXPECT_NEAR(f.kappa, -40, 2.0);  // ~ 3 sigma of the estimator at n = 20000
  }
  {
    const Fit f = FitMaximumLikelihood(Sample(mu, 25, 20000, 2));
    EXPECT_EQ(f.shape, Shape::kBipolar);
    EXPECT_GT(std::abs(f.mode.dot(mu)), std::cos(0.5 * M_PI / 180));
    EXPECT_NEAR(f.kappa, 25, 1.5);
  }
  {
    const Fit f = FitMaximumLikelihood(Sample(mu, 0.0, 20000, 3));
    EXPECT_EQ(f.shape, Shape::kUniform);
    EXPECT_GT(f.kappa, -5);  // the thesis' stop rule: no tunnel here
  }
}

TEST(Watson, IcosphereHypothesisSearchWithPriors) {
  const std::vector<Eigen::Vector3d> hyp = Icosphere(4);
  ASSERT_EQ(hyp.size(), 2562u);
  for (const auto& h : hyp) EXPECT_NEAR(h.norm(), 1.0, 1e-12);
  const Eigen::Vector3d mu = Eigen::Vector3d(1, 0.1, 0.05).normalized();
  const std::vector<Eigen::Vector3d> normals = Sample(mu, -60, 3000, 4);
  const std::vector<double> curv(normals.size(), 0.01);
  ModeSearch s = SearchGirdleMode(normals, curv, {}, hyp);
  // Vertex spacing of a level-4 icosphere is ~2.4 deg: the best vertex is within ~1.5 deg.
  EXPECT_GT(std::abs(s.mode.dot(mu)), std::cos(2.0 * M_PI / 180));
  EXPECT_LT(s.kappa, -20);
  // A confident prior pulls the choice towards it; a weak one does not override the data.
  Prior strong;
  strong.fit.mode = Eigen::Vector3d(1, 0.3, 0).normalized();
  strong.fit.kappa = -400;
  strong.gamma = 50;
  Prior weak = strong;
  weak.gamma = 0.01;
  const ModeSearch with_weak = SearchGirdleMode(normals, curv, {weak}, hyp);
  EXPECT_GT(std::abs(with_weak.mode.dot(mu)), std::cos(2.0 * M_PI / 180));
  const ModeSearch with_strong = SearchGirdleMode(normals, curv, {strong}, hyp);
  EXPECT_GT(std::abs(with_strong.mode.dot(strong.fit.mode)), std::abs(s.mode.dot(strong.fit.mode)));
  // Weights: normals far from the girdle plane (outliers) weigh less.
  std::vector<Eigen::Vector3d> with_outlier = normals;
  with_outlier.push_back(mu);
  std::vector<double> c2 = curv;
  c2.push_back(0.01);
  const ModeSearch o = SearchGirdleMode(with_outlier, c2, {}, hyp);
  EXPECT_LT(o.weights.back(), 0.5 * o.weights.front());
}

}  // namespace
}  // namespace tunnelsam::watson

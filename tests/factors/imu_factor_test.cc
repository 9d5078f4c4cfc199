#include "factors/imu_factor.h"

#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include "core/common/gravity.h"
#include "core/geometry/manifolds.h"
#include "core/geometry/so3.h"
#include "datasets/imu_simulator.h"
#include "datasets/scene.h"
#include "factors/bias_random_walk_factor.h"
#include "tests/test_util.h"

namespace tunnelsam {
namespace {

ImuNoise Noise() { return ImuNoise{2e-3, 1.7e-4, 3e-3, 2e-5}; }

ImuPreintegration SomeMotion(const ImuBias& b, int n = 100) {
  ImuPreintegration pim(Noise(), b);
  for (int k = 0; k < n; ++k) {
    const double t = k * 0.005;
    pim.Integrate(Eigen::Vector3d(0.5 * std::sin(3 * t), 0.3 * std::cos(2 * t), 9.81),
                  Eigen::Vector3d(0.4 * std::sin(2 * t), -0.3, 0.6 * std::cos(t)), 0.005);
  }
  return pim;
}

void PoseToArray(const Pose& T, double* x) {
  {
    Eigen::Map<Eigen::Vector3d> m_(x);
    m_ = T.p;
  }
  {
    Eigen::Map<Eigen::Quaterniond> m_(x + 3);
    m_ = T.q;
  }
}

TEST(ImuFactor, ZeroAtThePredictionAndValueCase) {
  ImuBias b;
  b.acc = Eigen::Vector3d(0.02, -0.01, 0.03);
  b.gyro = Eigen::Vector3d(0.001, 0.002, -0.001);
  const ImuPreintegration pim = SomeMotion(b);
  NavState xi;
  xi.T_W_B = Pose(so3::ExpQuat(Eigen::Vector3d(0.1, -0.2, 0.3)), Eigen::Vector3d(1, 2, 3));
  xi.v_W = Eigen::Vector3d(0.5, -0.2, 0.1);
  const NavState xj = pim.Predict(xi, b);
  double pi[7], pj[7], vi[3], vj[3], bi[6];
  PoseToArray(xi.T_W_B, pi);
  PoseToArray(xj.T_W_B, pj);
  {
    Eigen::Map<Eigen::Vector3d> m_(vi);
    m_ = xi.v_W;
  }
  {
    Eigen::Map<Eigen::Vector3d> m_(vj);
    m_ = xj.v_W;
  }
  {
    Eigen::Map<Eigen::Vector3d> m_(bi);
    m_ = b.acc;
  }
  {
    Eigen::Map<Eigen::Vector3d> m_(bi + 3);
    m_ = b.gyro;
  }
  const ImuFactor f(pim);
  double r[9];
  ASSERT_TRUE(f(pi, vi, bi, pj, vj, r));
  EXPECT_LT(Eigen::Map<Vector9d>(r).norm(), 1e-9);
  // Move p_j by d: e_p = R_j^T (-d), and r = U e with U^T U = Sigma^-1.
  const Eigen::Vector3d d(0.01, -0.02, 0.005);
  {
    Eigen::Map<Eigen::Vector3d> m_(pj);
    m_ += d;
  }
  ASSERT_TRUE(f(pi, vi, bi, pj, vj, r));
  Vector9d e = Vector9d::Zero();
  e.segment<3>(3) = xj.T_W_B.q.conjugate() * (-d);
  EXPECT_NEAR(Eigen::Map<Vector9d>(r).squaredNorm(), e.dot(pim.covariance().inverse() * e),
              1e-6 * e.dot(pim.covariance().inverse() * e));
  EXPECT_LT((pim.Error(xi, b, NavState{Pose(xj.T_W_B.q, xj.T_W_B.p + d), xj.v_W}) - e).norm(),
            1e-12);
}

// Jacobians in the tangent spaces of the manifolds against central differences
// (test::TangentJacobianError), at seeded states near the prediction (where the factor is
// used), and the analytic factor against its autodiff twin.
TEST(ImuFactor, JacobiansAgainstNumericDifferentiation) {
  std::mt19937_64 rng(17);
  std::normal_distribution<double> n(0, 1);
  PoseManifold pose_m;
  const std::vector<const ceres::Manifold*> manifolds = {&pose_m, nullptr, nullptr, &pose_m,
                                                         nullptr};
  for (int trial = 0; trial < 8; ++trial) {
    ImuBias b;
    b.acc = 0.02 * Eigen::Vector3d(n(rng), n(rng), n(rng));
    b.gyro = 0.002 * Eigen::Vector3d(n(rng), n(rng), n(rng));
    const ImuPreintegration pim = SomeMotion(b, 50 + 20 * trial);
    std::unique_ptr<ceres::CostFunction> cost(ImuFactor::Create(pim));
    std::unique_ptr<ceres::CostFunction> twin(ImuFactor::CreateAutoDiff(pim));
    NavState xi;
    xi.T_W_B = Pose(test::RandomQuaternion(rng), Eigen::Vector3d(n(rng), n(rng), n(rng)));
    xi.v_W = Eigen::Vector3d(n(rng), n(rng), n(rng));
    NavState xj = pim.Predict(xi, b);
    xj.T_W_B.q = xj.T_W_B.q * so3::ExpQuat<double>(0.05 * Eigen::Vector3d(n(rng), n(rng), n(rng)));
    xj.T_W_B.p += 0.1 * Eigen::Vector3d(n(rng), n(rng), n(rng));
    xj.v_W += 0.1 * Eigen::Vector3d(n(rng), n(rng), n(rng));
    double pi[7], pj[7], vi[3], vj[3], bi[6];
    PoseToArray(xi.T_W_B, pi);
    PoseToArray(xj.T_W_B, pj);
    for (int k = 0; k < 3; ++k)
      vi[k] = xi.v_W[k], vj[k] = xj.v_W[k], bi[k] = b.acc[k], bi[3 + k] = b.gyro[k];
    bi[0] += 0.01;  // away from the linearisation point
    bi[4] -= 0.001;
    const std::vector<double*> params = {pi, vi, bi, pj, vj};
    EXPECT_LT(test::TangentJacobianError(*cost, params, manifolds), 1e-6);
    EXPECT_LT(test::TangentJacobianError(*twin, params, manifolds), 1e-6);
    // The analytic factor against its autodiff twin: same residual, same Jacobians.
    double r1[9], r2[9], ja[5][9 * 7], jb[5][9 * 7];
    double* pa[5] = {ja[0], ja[1], ja[2], ja[3], ja[4]};
    double* pb[5] = {jb[0], jb[1], jb[2], jb[3], jb[4]};
    ASSERT_TRUE(cost->Evaluate(params.data(), r1, pa));
    ASSERT_TRUE(twin->Evaluate(params.data(), r2, pb));
    const int sizes[5] = {7, 3, 6, 7, 3};
    for (int i = 0; i < 9; ++i) EXPECT_NEAR(r1[i], r2[i], 1e-12 * (1 + std::abs(r2[i])));
    for (int b = 0; b < 5; ++b) {
      // Pose blocks: ambient Jacobians may differ along the quaternion norm; compare in the
      // tangent space.
      PoseManifold pm2;
      Eigen::Map<Eigen::Matrix<double, 9, Eigen::Dynamic, Eigen::RowMajor>> A(ja[b], 9, sizes[b]),
          B(jb[b], 9, sizes[b]);
      if (sizes[b] == 7) {
        Eigen::Matrix<double, 7, 6, Eigen::RowMajor> P;
        pm2.PlusJacobian(params[b], P.data());
        EXPECT_LT((A * P - B * P).norm(), 1e-9 * (1 + (B * P).norm())) << "block " << b;
      } else {
        EXPECT_LT((A - B).norm(), 1e-9 * (1 + B.norm())) << "block " << b;
      }
    }
  }
}

TEST(BiasRandomWalkFactor, ValueAndJacobians) {
  const ImuNoise nz = Noise();
  std::unique_ptr<ceres::CostFunction> cost(BiasRandomWalkFactor::Create(0.25, nz));
  double bi[6] = {0.1, 0.2, 0.3, 0.01, 0.02, 0.03}, bj[6] = {0.1, 0.2, 0.3, 0.01, 0.02, 0.031};
  const double* params[2] = {bi, bj};
  double r[6];
  ASSERT_TRUE(cost->Evaluate(params, r, nullptr));
  EXPECT_NEAR(r[5], 0.001 / (nz.gyro_walk * 0.5), 1e-9);
  EXPECT_NEAR(r[0], 0, 1e-15);
  EXPECT_LT(test::TangentJacobianError(*cost, {bi, bj}, {nullptr, nullptr}), 1e-7);
}

// A simulated flight: noise-free IMU for the Ceres test, and noisy vs noise-free IMU streams
// (same seed, white noise only) for the consistency test.
struct SimImu {
  std::unique_ptr<Trajectory> traj;
  std::vector<ImuSample> clean, noisy;
  std::vector<GroundTruthState> gt;
};
SimImu Simulate(double duration) {
  SimImu s;
  SceneConfig sc;
  EXPECT_TRUE(SceneConfig::FromPreset("glen-canyon", &sc).ok());  // long enough for 120 s
  sc.people = sc.scaffolds = sc.random_tags = 0;
  Scene scene;
  EXPECT_TRUE(Scene::Build(sc, 1, &scene).ok());
  FlightSummary sum;
  EXPECT_TRUE(PlanFlight(scene.spine(), duration, FlightConfig(), 2, &s.traj, &sum).ok());
  ImuCalibration cal{2e-3, 0.0, 1.7e-4, 0.0, 200, ""};  // white noise only
  ImuSimConfig cfg;
  cfg.initial_bias_acc = cfg.initial_bias_gyro = 0;
  for (int run = 0; run < 2; ++run) {
    cfg.noise_scale = run;
    EXPECT_TRUE(
        SimulateImu(*s.traj, cal, cfg, 9, 0, [&](const ImuSample& m, const GroundTruthState& g) {
          (run ? s.noisy : s.clean).push_back(m);
          if (!run) s.gt.push_back(g);
          return Status::Ok();
        }).ok());
  }
  return s;
}

TEST(ImuFactor, TwoKeyframeProblemRecoversThePerturbedState) {
  const SimImu sim = Simulate(30);
  const int64_t ti = 10'000'000'000LL, tj = 10'500'000'000LL;
  ImuPreintegration pim(Noise(), ImuBias{});
  ASSERT_TRUE(pim.IntegrateInterval(sim.clean, ti, tj).ok());
  const GroundTruthState& gi = sim.gt[2000];
  const GroundTruthState& gj = sim.gt[2100];
  ASSERT_EQ(gi.t_ns, ti);
  ASSERT_EQ(gj.t_ns, tj);
  double pi[7], pj[7], vi[3], vj[3], bi[6] = {0, 0, 0, 0, 0, 0};
  PoseToArray(gi.T_W_B, pi);
  {
    Eigen::Map<Eigen::Vector3d> m_(vi);
    m_ = gi.v_W;
  }
  // Start j 20 cm, 5 degrees and 0.3 m/s off.
  PoseToArray(Pose(gj.T_W_B.q * so3::ExpQuat(Eigen::Vector3d(0.05, -0.06, 0.04)),
                   gj.T_W_B.p + Eigen::Vector3d(0.2, -0.1, 0.1)),
              pj);
  {
    Eigen::Map<Eigen::Vector3d> m_(vj);
    m_ = gj.v_W + Eigen::Vector3d(0.3, 0, -0.2);
  }
  ceres::Problem problem;
  problem.AddResidualBlock(ImuFactor::Create(pim), nullptr, pi, vi, bi, pj, vj);
  problem.SetManifold(pi, new PoseManifold);
  problem.SetManifold(pj, new PoseManifold);
  problem.SetParameterBlockConstant(pi);
  problem.SetParameterBlockConstant(vi);
  problem.SetParameterBlockConstant(bi);
  ceres::Solver::Options opt;
  opt.linear_solver_type = ceres::DENSE_QR;
  ceres::Solver::Summary summary;
  ceres::Solve(opt, &problem, &summary);
  const Eigen::Map<Eigen::Vector3d> p(pj);
  const Eigen::Map<Eigen::Quaterniond> q(pj + 3);
  // Noise-free samples, zero-order hold over 0.5 s: what remains is the ZOH lag (mm).
  EXPECT_LT((p - gj.T_W_B.p).norm(), 2e-3);
  EXPECT_LT(q.angularDistance(gj.T_W_B.q), 1e-3);
  EXPECT_LT((Eigen::Map<Eigen::Vector3d>(vj) - gj.v_W).norm(), 5e-3);
  EXPECT_LT(summary.final_cost, 1e-12 + summary.initial_cost * 1e-9);
}

// Consistency: over 100 one-second segments the error of the noisy preintegration, with
// respect to the noise-free one of the same motion, has NEES inside the 95 % band of
// chi^2(9 x 100) / 100. The reference is the noise-free preintegration rather than the
// ground truth because zero-order hold itself lags by dt/2 (reported below), which the
// covariance does not model.
TEST(ImuPreintegration, DeadReckoningIsConsistentNees) {
  const SimImu sim = Simulate(125);
  double nees = 0, zoh_theta = 0, zoh_p = 0, sig_theta = 0, sig_p = 0;
  const int segments = 100;
  for (int k = 0; k < segments; ++k) {
    const int64_t ti = 12'000'000'000LL + k * 1'000'000'000LL, tj = ti + 1'000'000'000LL;
    ImuPreintegration a(Noise(), ImuBias{}), b(Noise(), ImuBias{});
    ASSERT_TRUE(a.IntegrateInterval(sim.noisy, ti, tj).ok());
    ASSERT_TRUE(b.IntegrateInterval(sim.clean, ti, tj).ok());
    const GroundTruthState& gi = sim.gt[(ti / 5'000'000LL)];
    const GroundTruthState& gj = sim.gt[(tj / 5'000'000LL)];
    ASSERT_EQ(gi.t_ns, ti);
    const NavState xi{gi.T_W_B, gi.v_W};
    const NavState ref = b.Predict(xi, ImuBias{});
    const Vector9d e = a.Error(xi, ImuBias{}, ref);
    nees += e.dot(a.covariance().inverse() * e);
    const Vector9d z = b.Error(xi, ImuBias{}, NavState{gj.T_W_B, gj.v_W});
    zoh_theta += z.head<3>().norm() / segments;
    zoh_p += z.segment<3>(3).norm() / segments;
    sig_theta += std::sqrt(a.covariance().topLeftCorner<3, 3>().trace()) / segments;
    sig_p += std::sqrt(a.covariance().block<3, 3>(3, 3).trace()) / segments;
  }
  nees /= segments;
  const double half = 1.96 * std::sqrt(2.0 * 9 * segments) / segments;
  std::printf(
      "mean NEES %.3f (95%% band %.3f..%.3f); zero-order-hold error vs truth per 1 s: "
      "%.2e rad, %.2e m (1-sigma noise %.2e rad, %.2e m)\n",
      nees, 9 - half, 9 + half, zoh_theta, zoh_p, sig_theta, sig_p);
  EXPECT_GT(nees, 9 - half);
  EXPECT_LT(nees, 9 + half);
}

}  // namespace
}  // namespace tunnelsam

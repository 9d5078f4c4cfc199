#include "datasets/trajectory.h"

#include <gtest/gtest.h>

#include "core/common/gravity.h"
#include "core/geometry/so3.h"
#include "datasets/analytic_spine.h"
#include "datasets/bspline.h"
#include "datasets/imu_simulator.h"
#include "tests/test_util.h"

namespace tunnelsam {
namespace {

TEST(UniformBSpline, PartitionOfUnityAndContinuity) {
  for (int k : {3, 5}) {
    const Eigen::MatrixXd M = UniformBSpline<1>::BasisMatrix(k);
    // At any u the weights (powers of u times M) sum to one.
    for (double u : {0.0, 0.3, 1.0}) {
      Eigen::VectorXd pw(k + 1);
      for (int i = 0; i <= k; ++i) pw[i] = std::pow(u, i);
      EXPECT_NEAR((M.transpose() * pw).sum(), 1.0, 1e-14);
    }
  }
  std::mt19937_64 rng(1);
  std::normal_distribution<double> n(0, 1);
  std::vector<Eigen::Matrix<double, 1, 1>> c(20);
  for (auto& v : c) v[0] = n(rng);
  const UniformBSpline<1> s(5, 0.0, 0.1, c);
  // Derivatives up to order 4 are continuous across segment joints (C^4).
  for (int j = 4; j < 14; ++j) {
    const double t = (j + 2.5) * 0.1;
    Eigen::Matrix<double, 1, 1> a[5], b[5];
    s.Evaluate(t - 1e-9, 4, a);
    s.Evaluate(t + 1e-9, 4, b);
    for (int d = 0; d <= 4; ++d) EXPECT_NEAR(a[d][0], b[d][0], 1e-4 * (1 + std::abs(a[d][0]))) << d;
  }
  // Derivative output against central differences of the value.
  Eigen::Matrix<double, 1, 1> d[4];
  s.Evaluate(0.93, 3, d);
  const double h = 1e-5;
  EXPECT_NEAR(d[1][0], (s(0.93 + h)[0] - s(0.93 - h)[0]) / (2 * h), 1e-6);
}

KnotChain InclineChain() {
  AnalyticSpine a(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX());
  a.AddStraight(20);
  a.AddArc(M_PI / 6, 10, -Eigen::Vector3d::UnitY());
  a.AddStraight(20);
  MapConfig cfg;
  KnotChain c(cfg);
  EXPECT_TRUE(a.ToKnotChain(
                   cfg, [](double) { return 1.5; }, &c)
                  .ok());
  return c;
}

std::unique_ptr<Trajectory> Flight(const KnotChain& c, double duration, FlightSummary* sum) {
  std::unique_ptr<Trajectory> t;
  const Status st = PlanFlight(c, duration, FlightConfig(), 7, &t, sum);
  EXPECT_TRUE(st.ok()) << st.message();
  return t;
}

TEST(Trajectory, PhasesSpeedsAndDerivatives) {
  const KnotChain c = InclineChain();
  FlightSummary sum;
  const auto traj = Flight(c, 60.0, &sum);
  EXPECT_GE(sum.peak_speed, 0.5);
  EXPECT_LE(sum.peak_speed, 3.0 + 1e-9);
  EXPECT_TRUE(sum.reaches_gate);
  // Still on the floor at the start: no motion, accelerometer reads +g along body z.
  const MavState s0 = traj->At(1.0);
  EXPECT_LT(s0.v_W.norm(), 1e-12);
  EXPECT_LT((s0.specific_force_B - Eigen::Vector3d(0, 0, kGravity)).norm(), 1e-9);
  EXPECT_NEAR(c.ClosestPoint(s0.T_W_B.p).distance, 1.5 - FlightConfig().ground_clearance, 1e-3);
  double max_speed = 0;
  for (double t = 0.5; t < 59.5; t += 0.37) {
    const MavState s = traj->At(t);
    max_speed = std::max(max_speed, s.v_W.norm());
    const double h = 1e-4;
    const MavState a = traj->At(t - h), b = traj->At(t + h);
    EXPECT_LT((s.v_W - (b.T_W_B.p - a.T_W_B.p) / (2 * h)).norm(), 1e-6) << t;
    EXPECT_LT((s.a_W - (b.v_W - a.v_W) / (2 * h)).norm(), 1e-5) << t;
    const Eigen::Vector3d w = so3::LogQuat(a.T_W_B.q.conjugate() * b.T_W_B.q) / (2 * h);
    EXPECT_LT((s.omega_B - w).norm(), 1e-6) << t;
    // Thrust along body z: the specific force has no body x/y component.
    EXPECT_LT(s.specific_force_B.head<2>().norm(), 1e-9);
    // Inside the tunnel.
    EXPECT_LT(c.ClosestPoint(s.T_W_B.p).distance, 1.4);
  }
  EXPECT_GT(max_speed, 0.5);
  EXPECT_LT(max_speed, 3.3);
  FlightSummary short_sum;
  std::unique_ptr<Trajectory> t;
  EXPECT_FALSE(PlanFlight(c, 10.0, FlightConfig(), 1, &t, &short_sum).ok());
}

// Noise-free IMU, integrated with RK4 (steps of two samples, the middle one as midpoint),
// must reproduce the ground truth; zero-order hold (what the estimator does) is reported.
TEST(ImuSimulator, Rk4IntegrationReproducesGroundTruth) {
  const KnotChain c = InclineChain();
  FlightSummary sum;
  const auto traj = Flight(c, 40.0, &sum);
  ImuCalibration cal{2e-3, 3e-3, 1.7e-4, 2e-5, 200, ""};
  ImuSimConfig cfg;
  cfg.noise_scale = 0;
  std::vector<ImuSample> imu;
  std::vector<GroundTruthState> gt;
  ASSERT_TRUE(
      SimulateImu(*traj, cal, cfg, 3, 0, [&](const ImuSample& m, const GroundTruthState& g) {
        imu.push_back(m);
        gt.push_back(g);
        return Status::Ok();
      }).ok());
  ASSERT_EQ(imu.size(), 8001u);
  // Start at 5 s (in flight), integrate 10 s.
  const size_t i0 = 1000, i1 = 3000;
  struct X {
    Eigen::Vector4d q;  // w x y z
    Eigen::Vector3d v, p;
  };
  auto deriv = [](const X& x, const ImuSample& m) {
    const Eigen::Quaterniond q(x.q[0], x.q[1], x.q[2], x.q[3]);
    const Eigen::Quaterniond dq = q * Eigen::Quaterniond(0, m.gyro.x(), m.gyro.y(), m.gyro.z());
    X d;
    d.q = 0.5 * Eigen::Vector4d(dq.w(), dq.x(), dq.y(), dq.z());
    d.v = q.normalized() * m.acc + GravityW();
    d.p = x.v;
    return d;
  };
  auto add = [](const X& x, const X& d, double h) {
    return X{x.q + h * d.q, x.v + h * d.v, x.p + h * d.p};
  };
  X x{Eigen::Vector4d(gt[i0].T_W_B.q.w(), gt[i0].T_W_B.q.x(), gt[i0].T_W_B.q.y(),
                      gt[i0].T_W_B.q.z()),
      gt[i0].v_W, gt[i0].T_W_B.p};
  const double H = 2.0 / 200;
  for (size_t i = i0; i + 2 <= i1; i += 2) {
    const X k1 = deriv(x, imu[i]);
    const X k2 = deriv(add(x, k1, H / 2), imu[i + 1]);
    const X k3 = deriv(add(x, k2, H / 2), imu[i + 1]);
    const X k4 = deriv(add(x, k3, H), imu[i + 2]);
    x.q += H / 6 * (k1.q + 2 * k2.q + 2 * k3.q + k4.q);
    x.v += H / 6 * (k1.v + 2 * k2.v + 2 * k3.v + k4.v);
    x.p += H / 6 * (k1.p + 2 * k2.p + 2 * k3.p + k4.p);
    x.q.normalize();
  }
  const double rk4_err = (x.p - gt[i1].T_W_B.p).norm();
  // Zero-order hold, as IMU.md integrates.
  Eigen::Matrix3d R = gt[i0].T_W_B.R();
  Eigen::Vector3d v = gt[i0].v_W, p = gt[i0].T_W_B.p;
  const double dt = 1.0 / 200;
  for (size_t i = i0; i < i1; ++i) {
    const Eigen::Vector3d a = R * imu[i].acc + GravityW();
    p += v * dt + 0.5 * a * dt * dt;
    v += a * dt;
    R = R * so3::Exp<double>(imu[i].gyro * dt);
  }
  const double zoh_err = (p - gt[i1].T_W_B.p).norm();
  std::printf("10 s of noise-free IMU: RK4 position error %.3e m, zero-order hold %.3e m\n",
              rk4_err, zoh_err);
  EXPECT_LT(rk4_err, 1e-5);
  EXPECT_GT(zoh_err, rk4_err);  // ZOH is first order: worse, but reported, not required
}

TEST(ImuSimulator, NoiseStatisticsFollowKalibrDensities) {
  const KnotChain c = InclineChain();
  FlightSummary sum;
  const auto traj = Flight(c, 30.0, &sum);
  ImuCalibration cal{2e-3, 0.0, 1.7e-4, 0.0, 200, ""};
  ImuSimConfig cfg;
  cfg.initial_bias_acc = 0;
  cfg.initial_bias_gyro = 0;
  double sum_a = 0, sum_g = 0;
  size_t n = 0;
  ASSERT_TRUE(
      SimulateImu(*traj, cal, cfg, 11, 0, [&](const ImuSample& m, const GroundTruthState& g) {
        const MavState x = traj->At(g.t_ns * 1e-9);
        sum_a += (m.acc - x.specific_force_B).squaredNorm();
        sum_g += (m.gyro - x.omega_B).squaredNorm();
        ++n;
        return Status::Ok();
      }).ok());
  const double sa = std::sqrt(sum_a / (3 * n)), sg = std::sqrt(sum_g / (3 * n));
  EXPECT_NEAR(sa, 2e-3 * std::sqrt(200.0), 0.03 * 2e-3 * std::sqrt(200.0));
  EXPECT_NEAR(sg, 1.7e-4 * std::sqrt(200.0), 0.03 * 1.7e-4 * std::sqrt(200.0));
}

}  // namespace
}  // namespace tunnelsam

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "core/common/gravity.h"
#include "core/geometry/so3.h"
#include "core/imu/preintegration.h"
#include "tests/test_util.h"

namespace tunnelsam {
namespace {

ImuNoise Noise() { return ImuNoise{2e-3, 1.7e-4, 3e-3, 2e-5}; }

TEST(ImuPreintegration, StationaryLevelImu) {
  ImuPreintegration pim(Noise(), ImuBias{});
  for (int k = 0; k < 200; ++k)
    pim.Integrate(Eigen::Vector3d(0, 0, 9.81), Eigen::Vector3d::Zero(), 0.005);
  EXPECT_NEAR(pim.dt(), 1.0, 1e-12);
  EXPECT_LT((pim.delta_R() - Eigen::Matrix3d::Identity()).norm(), 1e-15);
  EXPECT_LT((pim.delta_v() - Eigen::Vector3d(0, 0, 9.81)).norm(), 1e-12);
  EXPECT_LT((pim.delta_p() - Eigen::Vector3d(0, 0, 4.905)).norm(), 1e-12);
  // A resting IMU predicts a resting robot.
  NavState x;
  x.T_W_B.p = Eigen::Vector3d(1, 2, 3);
  const NavState y = pim.Predict(x, ImuBias{});
  EXPECT_LT((y.T_W_B.p - x.T_W_B.p).norm(), 1e-12);
  EXPECT_LT(y.v_W.norm(), 1e-12);
  EXPECT_LT(pim.Error(x, ImuBias{}, x).norm(), 1e-12);
}

TEST(ImuPreintegration, ConstantRatesAgainstClosedForm) {
  const Eigen::Vector3d w(0.3, -0.2, 0.5), a(0.4, -0.1, 9.7);
  const double T = 2.0;
  double prev_err = 0;
  for (int n : {2000, 4000, 8000}) {
    ImuPreintegration pim(Noise(), ImuBias{});
    for (int k = 0; k < n; ++k) pim.Integrate(a, w, T / n);
    // Rotation: exact for constant rate.
    EXPECT_LT(so3::Log<double>(pim.delta_R().transpose() * so3::Exp<double>(w * T)).norm(), 1e-12);
    // Velocity: dv = int_0^T Exp(w t) a dt = T Jl(w T) a; zero-order hold converges in dt.
    const Eigen::Vector3d dv = T * so3::LeftJacobian(w * T) * a;
    const double err = (pim.delta_v() - dv).norm();
    // Holding each sample over [t_k, t_k+1) lags by dt/2: the error is dt/2 (Exp(wT) - I) a
    // to first order.
    const double model =
        0.5 * (T / n) * ((so3::Exp<double>(w * T) - Eigen::Matrix3d::Identity()) * a).norm();
    EXPECT_NEAR(err, model, 0.02 * model);
    if (prev_err > 0) {
      EXPECT_NEAR(prev_err / err, 2.0, 0.05);  // first order: halves with dt
    }
    prev_err = err;
  }
}

// A time-varying motion sampled at points in time (as the simulator and an IMU's data
// register do): IntegrateInterval's midpoint rule converges in dt^2, GTSAM's hold in dt, both
// against a 16x finer midpoint reference; at 200 Hz the midpoint error is far below the hold's.
TEST(ImuPreintegration, MidpointIntervalIsSecondOrder) {
  auto acc = [](double t) { return Eigen::Vector3d(2 * std::sin(3 * t), -std::cos(2 * t), 9.81); };
  auto gyro = [](double t) { return Eigen::Vector3d(0.8 * std::cos(4 * t), 0.5, -0.6 * t); };
  auto run = [&](double rate, const std::string& rule) {
    std::vector<ImuSample> s;
    for (int k = 0; k <= static_cast<int>(1.2 * rate); ++k) {
      ImuSample m;
      m.t_ns = std::llround(k / rate * 1e9);
      m.acc = acc(k / rate);
      m.gyro = gyro(k / rate);
      s.push_back(m);
    }
    ImuPreintegrationConfig c;
    c.integration = rule;
    ImuPreintegration p(Noise(), ImuBias{}, c);
    EXPECT_TRUE(p.IntegrateInterval(s, 1'000'000, 1'001'000'000).ok());
    return p;
  };
  const ImuPreintegration ref = run(3200, "midpoint");
  auto err = [&](const ImuPreintegration& p) {
    return (p.delta_p() - ref.delta_p()).norm() + (p.delta_v() - ref.delta_v()).norm() +
           so3::Log<double>(p.delta_R().transpose() * ref.delta_R()).norm();
  };
  const double m200 = err(run(200, "midpoint")), m400 = err(run(400, "midpoint"));
  const double h200 = err(run(200, "hold")), h400 = err(run(400, "hold"));
  std::printf("1 s of motion, error vs reference: midpoint %.2e / %.2e, hold %.2e / %.2e\n", m200,
              m400, h200, h400);
  EXPECT_NEAR(m200 / m400, 4.0, 0.6);  // second order
  EXPECT_NEAR(h200 / h400, 2.0, 0.3);  // first order
  EXPECT_LT(m200, 0.05 * h200);
}

TEST(ImuPreintegration, CovarianceDiagonalAgainstAnalytic) {
  const ImuNoise nz = Noise();
  ImuPreintegration pim(nz, ImuBias{});
  const double T = 1.0, dt = 0.001;
  for (int k = 0; k < 1000; ++k)
    pim.Integrate(Eigen::Vector3d(0, 0, 9.81), Eigen::Vector3d::Zero(), dt);
  const Matrix9d& S = pim.covariance();
  const double sg2 = nz.gyro_noise * nz.gyro_noise, sa2 = nz.acc_noise * nz.acc_noise;
  // Attitude: sg^2 T. Along gravity (z): sa^2 T and sa^2 T^3 / 3. Across gravity the
  // attitude error tilts g into the velocity: + g^2 sg^2 T^3 / 3 and, in position,
  // + g^2 sg^2 T^5 / 20 (integrals of a Brownian attitude error). O(dt) differences only.
  const double g2 = kGravity * kGravity, T3 = T * T * T, T5 = T3 * T * T;
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(S(i, i), sg2 * T, 1e-9 * sg2);
    const double v = sa2 * T + (i < 2 ? g2 * sg2 * T3 / 3 : 0.0);
    const double p = sa2 * T3 / 3 + (i < 2 ? g2 * sg2 * T5 / 20 : 0.0);
    EXPECT_NEAR(S(6 + i, 6 + i), v, 2e-3 * v) << i;
    EXPECT_NEAR(S(3 + i, 3 + i), p, 2e-3 * p) << i;
  }
  // Gravity couples attitude error into position and velocity: off-diagonal blocks.
  EXPECT_GT(std::abs(S(0, 7)), 0.0);
}

// Raw samples of a varied motion.
struct Seq {
  std::vector<Eigen::Vector3d> acc, gyro;
  double dt = 0.005;
};
Seq Motion(int n) {
  Seq s;
  for (int k = 0; k < n; ++k) {
    const double t = k * s.dt;
    s.acc.push_back(
        Eigen::Vector3d(0.5 * std::sin(3 * t), 0.3 * std::cos(2 * t), 9.81 + 0.2 * std::sin(t)));
    s.gyro.push_back(
        Eigen::Vector3d(0.4 * std::sin(2 * t), -0.3 * std::cos(t), 0.6 * std::sin(1.5 * t)));
  }
  return s;
}
// Held steps (Integrate) or midpoint steps (IntegrateMidpoint) of the same samples.
ImuPreintegration Preintegrate(const Seq& s, const ImuBias& b, bool midpoint = false) {
  ImuPreintegration pim(Noise(), b);
  for (size_t k = 0; k < s.acc.size(); ++k) {
    if (midpoint) {
      pim.IntegrateMidpoint(s.acc[k], s.gyro[k], s.dt);
    } else {
      pim.Integrate(s.acc[k], s.gyro[k], s.dt);
    }
  }
  return pim;
}

TEST(ImuPreintegration, BiasJacobiansAgainstFiniteDifferences) {
  const Seq s = Motion(300);
  ImuBias b0;
  b0.acc = Eigen::Vector3d(0.05, -0.02, 0.03);
  b0.gyro = Eigen::Vector3d(0.002, 0.001, -0.003);
  for (bool mid : {false, true}) {
    SCOPED_TRACE(mid ? "midpoint" : "hold");
    const ImuPreintegration p0 = Preintegrate(s, b0, mid);
    const double h = 1e-5;
    Eigen::Matrix3d JR, Jpa, Jpg, Jva, Jvg;
    for (int i = 0; i < 3; ++i) {
      ImuBias bp = b0, bm = b0;
      bp.gyro[i] += h;
      bm.gyro[i] -= h;
      const ImuPreintegration pp = Preintegrate(s, bp, mid), pm = Preintegrate(s, bm, mid);
      JR.col(i) = so3::Log<double>(pm.delta_R().transpose() * pp.delta_R()) / (2 * h);
      Jpg.col(i) = (pp.delta_p() - pm.delta_p()) / (2 * h);
      Jvg.col(i) = (pp.delta_v() - pm.delta_v()) / (2 * h);
      bp = b0;
      bm = b0;
      bp.acc[i] += h;
      bm.acc[i] -= h;
      const ImuPreintegration qp = Preintegrate(s, bp, mid), qm = Preintegrate(s, bm, mid);
      Jpa.col(i) = (qp.delta_p() - qm.delta_p()) / (2 * h);
      Jva.col(i) = (qp.delta_v() - qm.delta_v()) / (2 * h);
    }
    auto rel = [](const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
      return (a - b).norm() / b.norm();
    };
    EXPECT_LT(rel(p0.d_R_d_bg(), JR), 1e-6);
    EXPECT_LT(rel(p0.d_p_d_ba(), Jpa), 1e-6);
    EXPECT_LT(rel(p0.d_p_d_bg(), Jpg), 1e-6);
    EXPECT_LT(rel(p0.d_v_d_ba(), Jva), 1e-6);
    EXPECT_LT(rel(p0.d_v_d_bg(), Jvg), 1e-6);
  }
  const ImuPreintegration p0 = Preintegrate(s, b0);
  // First-order correction is close to re-integration for a small bias change, and
  // Reintegrate() gives exactly what integrating with the new bias gives.
  ImuBias b1 = b0;
  b1.gyro += Eigen::Vector3d(1e-4, -2e-4, 1e-4);
  b1.acc += Eigen::Vector3d(1e-3, 0, -1e-3);
  Eigen::Matrix3d dR;
  Eigen::Vector3d dp, dv;
  p0.CorrectedDeltas(b1, &dR, &dp, &dv);
  const ImuPreintegration p1 = Preintegrate(s, b1);
  EXPECT_LT((dv - p1.delta_v()).norm(), 1e-6);
  EXPECT_LT(so3::Log<double>(dR.transpose() * p1.delta_R()).norm(), 1e-8);
  ImuPreintegration p2 = p0;
  EXPECT_FALSE(p2.NeedsReintegration(b1));
  b1.gyro += Eigen::Vector3d(0.01, 0, 0);
  EXPECT_TRUE(p2.NeedsReintegration(b1));
  p2.Reintegrate(b1);
  const ImuPreintegration p3 = Preintegrate(s, b1);
  EXPECT_LT((p2.delta_p() - p3.delta_p()).norm(), 1e-15);
  EXPECT_LT((p2.covariance() - p3.covariance()).norm(), 1e-20);
}

// One covariance step Sigma' = A Sigma A^T + B Sa/dt B^T + C Sg/dt C^T with A, B, C taken
// numerically: the derivatives of one zero-order-hold update (IMU.md) in NavState's chart
// with respect to the deltas, the accelerometer and the gyro sample.
TEST(ImuPreintegration, CovariancePropagationMatchesNumericJacobians) {
  const Seq s = Motion(50);
  ImuPreintegration pim = Preintegrate(s, ImuBias{});
  const Eigen::Vector3d a(0.7, -0.4, 9.6), w(0.5, -0.8, 0.3);
  const double dt = 0.01;
  const Eigen::Matrix3d R0 = pim.delta_R();
  const Eigen::Vector3d p0 = pim.delta_p(), v0 = pim.delta_v();
  // x = [dtheta, dp, dv, eta_a, eta_g]: chart perturbation of the deltas and sample noise.
  auto f = [&](const Eigen::VectorXd& x) -> Eigen::VectorXd {
    const Eigen::Matrix3d R = R0 * so3::Exp<double>(x.head<3>());
    const Eigen::Vector3d p = p0 + R0 * x.segment<3>(3), v = v0 + R0 * x.segment<3>(6);
    const Eigen::Vector3d ak = a + x.segment<3>(9), wk = w + x.segment<3>(12);
    const Eigen::Vector3d p2 = p + v * dt + 0.5 * R * ak * dt * dt, v2 = v + R * ak * dt;
    const Eigen::Matrix3d R2 = R * so3::Exp<double>(wk * dt);
    const Eigen::Matrix3d R1 = R0 * so3::Exp<double>(w * dt);
    const Eigen::Vector3d p1 = p0 + v0 * dt + 0.5 * R0 * a * dt * dt, v1 = v0 + R0 * a * dt;
    Eigen::VectorXd out(9);
    out.head<3>() = so3::Log<double>(R1.transpose() * R2);
    out.segment<3>(3) = R1.transpose() * (p2 - p1);
    out.tail<3>() = R1.transpose() * (v2 - v1);
    return out;
  };
  const Eigen::MatrixXd J = test::NumericJacobian(f, Eigen::VectorXd::Zero(15), 1e-6);
  const Eigen::MatrixXd A = J.leftCols(9), B = J.middleCols(9, 3), C = J.rightCols(3);
  const ImuNoise nz = Noise();
  const Matrix9d before = pim.covariance();
  pim.Integrate(a, w, dt);
  const Matrix9d expected = A * before * A.transpose() +
                            nz.acc_noise * nz.acc_noise / dt * B * B.transpose() +
                            nz.gyro_noise * nz.gyro_noise / dt * C * C.transpose();
  EXPECT_LT((pim.covariance() - expected).norm(), 1e-6 * expected.norm());
}

TEST(ImuPreintegration, IntervalClippingAndBadInput) {
  std::vector<ImuSample> s;
  for (int k = 0; k < 11; ++k) {
    ImuSample m;
    m.t_ns = 1'000'000'000LL + k * 5'000'000LL;
    m.acc = Eigen::Vector3d(0, 0, 9.81 + k);  // distinguishable samples
    s.push_back(m);
  }
  // From 2.5 ms after sample 0 to 2.5 ms after sample 4. Hold: sample 0 held 2.5 ms, samples
  // 1-3 held 5 ms each, sample 4 held 2.5 ms.
  ImuPreintegrationConfig hold_cfg;
  hold_cfg.integration = "hold";
  ImuPreintegration hold(Noise(), ImuBias{}, hold_cfg);
  ASSERT_TRUE(hold.IntegrateInterval(s, 1'002'500'000LL, 1'022'500'000LL).ok());
  EXPECT_NEAR(hold.dt(), 0.02, 1e-12);
  EXPECT_NEAR(hold.delta_v().z(), 0.0025 * 9.81 + 0.005 * (10.81 + 11.81 + 12.81) + 0.0025 * 13.81,
              1e-12);
  EXPECT_EQ(hold.num_samples(), 5u);
  // Midpoint (the default): the samples interpolated linearly, a z of 9.81 + 200 t over the
  // 20 ms from t = 2.5 ms, mean 9.81 + 2.5 (5 pieces, the first and last clipped).
  ImuPreintegration pim(Noise(), ImuBias{});
  ASSERT_TRUE(pim.IntegrateInterval(s, 1'002'500'000LL, 1'022'500'000LL).ok());
  EXPECT_NEAR(pim.dt(), 0.02, 1e-12);
  EXPECT_NEAR(pim.delta_v().z(), 0.02 * (9.81 + 2.5), 1e-12);
  EXPECT_EQ(pim.num_samples(), 5u);
  // The same with epoch time stamps (2023, ~1.7e18 ns: beyond a double's exact integers).
  const int64_t epoch = 1'703'412'345'678'901'237LL;
  std::vector<ImuSample> late = s;
  for (ImuSample& m : late) m.t_ns += epoch;
  ImuPreintegration pim_late(Noise(), ImuBias{});
  ASSERT_TRUE(
      pim_late.IntegrateInterval(late, epoch + 1'002'500'000LL, epoch + 1'022'500'000LL).ok());
  EXPECT_NEAR(pim_late.delta_v().z(), 0.02 * (9.81 + 2.5), 1e-12);
  ImuPreintegrationConfig bad_cfg;
  bad_cfg.integration = "euler";
  std::string why;
  EXPECT_FALSE(bad_cfg.IsValid(&why));
  EXPECT_NE(why.find("midpoint"), std::string::npos) << why;
  ImuPreintegration bad(Noise(), ImuBias{});
  EXPECT_FALSE(bad.IntegrateInterval(s, 1'010'000'000LL, 1'005'000'000LL).ok());  // reversed
  EXPECT_FALSE(bad.IntegrateInterval(s, 900'000'000LL, 1'010'000'000LL).ok());  // no sample before
  EXPECT_FALSE(bad.IntegrateInterval(s, 1'040'000'000LL, 1'200'000'000LL).ok());  // data ends
  std::vector<ImuSample> gap = s;
  for (size_t k = 6; k < gap.size(); ++k) gap[k].t_ns += 100'000'000LL;  // 0.1 s dropout
  // Bridged with bridge_max_gap 2 s: the 0.105 s from sample 5 to sample 6 as one step, the
  // mean of the two (midpoint) or sample 5 held (hold), whose noise is the unknown
  // acceleration / rate (bridge sigmas 5 m/s^2, 1 rad/s).
  ImuPreintegrationConfig bridge;
  bridge.bridge_max_gap = 2;
  bridge.bridge_accel_sigma = 5;
  bridge.bridge_gyro_sigma = 1;
  ImuPreintegration bridged(Noise(), ImuBias{}, bridge);
  ASSERT_TRUE(bridged.IntegrateInterval(gap, 1'000'000'000LL, 1'140'000'000LL).ok());
  EXPECT_NEAR(bridged.bridged(), 0.105, 1e-12);
  EXPECT_NEAR(bridged.dt(), 0.14, 1e-12);
  // 5 ms pieces 0-1 ... 4-5 and 6-7, 7-8 at their means 10.31 ... 14.31 and 16.31, 17.31.
  const double pieces = 0.005 * (10.31 + 11.31 + 12.31 + 13.31 + 14.31 + 16.31 + 17.31);
  EXPECT_NEAR(bridged.delta_v().z(), pieces + 0.105 * (14.81 + 15.81) / 2, 1e-9);
  ImuPreintegrationConfig bridge_hold = bridge;
  bridge_hold.integration = "hold";
  ImuPreintegration held(Noise(), ImuBias{}, bridge_hold);
  ASSERT_TRUE(held.IntegrateInterval(gap, 1'000'000'000LL, 1'140'000'000LL).ok());
  EXPECT_NEAR(held.bridged(), 0.105, 1e-12);
  EXPECT_NEAR(held.delta_v().z(),
              0.005 * (9.81 + 10.81 + 11.81 + 12.81 + 13.81 + 15.81 + 16.81) + 0.105 * 14.81, 1e-9);
  const Matrix9d C = bridged.covariance();                              // [rot, pos, vel]
  EXPECT_NEAR(C(6, 6), 25 * 0.105 * 0.105, 0.01 * 25 * 0.105 * 0.105);  // (a T)^2
  EXPECT_NEAR(C(0, 0), 1 * 0.105 * 0.105, 0.01 * 0.105 * 0.105);        // (w T)^2
  ImuPreintegration plain(Noise(), ImuBias{});
  ASSERT_TRUE(plain.IntegrateInterval(s, 1'000'000'000LL, 1'040'000'000LL).ok());
  EXPECT_LT(plain.covariance()(6, 6), 1e-3 * C(6, 6));
  // A piece of the dropout (the 0.055 s from 1.075 s to sample 6: the gap spans keyframes)
  // adds its share, sigma^2 T dt, so that the pieces add up to the whole gap's (sigma T)^2.
  ImuPreintegration piece(Noise(), ImuBias{}, bridge);
  ASSERT_TRUE(piece.IntegrateInterval(gap, 1'075'000'000LL, 1'130'000'000LL).ok());
  EXPECT_NEAR(piece.bridged(), 0.055, 1e-12);
  EXPECT_NEAR(piece.covariance()(6, 6), 25 * 0.105 * 0.055, 0.01 * 25 * 0.105 * 0.055);
  EXPECT_NEAR(piece.covariance()(0, 0), 1 * 0.105 * 0.055, 0.01 * 0.105 * 0.055);
  bridged.Reintegrate(ImuBias{});  // keeps the bridged step as a bridge
  EXPECT_NEAR(bridged.covariance()(6, 6), C(6, 6), 1e-12);
  // Bridged by default (bridge_max_gap 0.6 s) too; not beyond bridge_max_gap, nor with it at
  // or below max_gap: an error naming the gap.
  ImuPreintegration by_default(Noise(), ImuBias{});
  ASSERT_TRUE(by_default.IntegrateInterval(gap, 1'000'000'000LL, 1'140'000'000LL).ok());
  EXPECT_NEAR(by_default.bridged(), 0.105, 1e-12);
  ImuPreintegrationConfig off;
  off.bridge_max_gap = 0;
  ImuPreintegration unbridged(Noise(), ImuBias{}, off);
  const Status g = unbridged.IntegrateInterval(gap, 1'000'000'000LL, 1'100'000'000LL);
  EXPECT_NE(g.message().find("gap"), std::string::npos) << g.message();
  std::vector<ImuSample> gap7 = s;
  for (size_t k = 6; k < gap7.size(); ++k) gap7[k].t_ns += 700'000'000LL;  // 0.7 s
  const Status g7 = bad.IntegrateInterval(gap7, 1'000'000'000LL, 1'800'000'000LL);
  EXPECT_NE(g7.message().find("exceeds max_gap"), std::string::npos) << g7.message();
  std::vector<ImuSample> long_gap = s;
  for (size_t k = 6; k < long_gap.size(); ++k) long_gap[k].t_ns += 3'000'000'000LL;
  ImuPreintegration strict(Noise(), ImuBias{}, bridge);
  EXPECT_FALSE(strict.IntegrateInterval(long_gap, 1'000'000'000LL, 3'100'000'000LL).ok());
  std::vector<ImuSample> dup = s;
  dup[3].t_ns = dup[2].t_ns;
  const Status d = bad.IntegrateInterval(dup, 1'000'000'000LL, 1'040'000'000LL);
  EXPECT_NE(d.message().find("duplicates"), std::string::npos) << d.message();
}

}  // namespace
}  // namespace tunnelsam

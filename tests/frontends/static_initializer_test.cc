#include "frontends/imu/static_initializer.h"

#include <gtest/gtest.h>

#include <random>

#include "core/common/gravity.h"
#include "datasets/imu_simulator.h"
#include "datasets/scene.h"

namespace tunnelsam {
namespace {

struct Sim {
  std::vector<ImuSample> imu;
  std::vector<GroundTruthState> gt;
};

Sim Simulate(double rest, double tilt_deg) {
  SceneConfig sc;
  EXPECT_TRUE(SceneConfig::FromPreset("straight", &sc).ok());
  Scene scene;
  EXPECT_TRUE(Scene::Build(sc, 1, &scene).ok());
  FlightConfig fc;
  fc.rest_before = rest;
  std::unique_ptr<Trajectory> traj;
  FlightSummary sum;
  EXPECT_TRUE(PlanFlight(scene.spine(), 25, fc, 3, &traj, &sum).ok());
  const ImuCalibration cal{2e-3, 3e-3, 1.7e-4, 2e-5, 200, ""};
  ImuSimConfig cfg;
  Sim s;
  // A tilted IMU mount: rotate every sample (and the ground truth) by a fixed roll.
  const Eigen::Matrix3d R_B_I(Eigen::AngleAxisd(tilt_deg * M_PI / 180, Eigen::Vector3d::UnitX()));
  EXPECT_TRUE(
      SimulateImu(*traj, cal, cfg, 5, 0, [&](const ImuSample& m, const GroundTruthState& g) {
        ImuSample r = m;
        r.acc = R_B_I.transpose() * m.acc;
        r.gyro = R_B_I.transpose() * m.gyro;
        s.imu.push_back(r);
        GroundTruthState h = g;
        h.T_W_B.q = g.T_W_B.q * Eigen::Quaterniond(R_B_I);
        h.bg = R_B_I.transpose() * g.bg;
        h.ba = R_B_I.transpose() * g.ba;
        s.gt.push_back(h);
        return Status::Ok();
      }).ok());
  return s;
}

TEST(StaticInitializer, FindsTheRestAndRecoversGravityAndGyroBias) {
  for (double tilt : {0.0, 7.0}) {
    const Sim s = Simulate(2.0, tilt);
    StaticInitResult r;
    const Status st = FindStaticInit(s.imu, StaticInitConfig(), &r);
    ASSERT_TRUE(st.ok()) << st.message();
    EXPECT_EQ(r.t_begin_ns, 0);
    EXPECT_GT(r.t_end_ns, 1'000'000'000LL);  // most of the 2 s rest
    EXPECT_LE(r.t_end_ns, 2'000'000'000LL);  // and not into the take-off
    const GroundTruthState& g = s.gt[r.samples / 2];
    // Gyro bias: the mean of N samples, sigma_g / sqrt(N dt).
    const double sig_bg = 1.7e-4 / std::sqrt(r.samples * 0.005);
    EXPECT_LT((r.gyro_bias - g.bg).cwiseAbs().maxCoeff(), 4 * sig_bg);
    // Roll and pitch: true up to the accelerometer bias across gravity (ba / g).
    const Eigen::Matrix3d R = g.T_W_B.R();
    const double roll = std::atan2(R(2, 1), R(2, 2)), pitch = std::asin(-R(2, 0));
    const double tol =
        g.ba.head<2>().norm() / kGravity + 4 * 2e-3 / std::sqrt(r.samples * 0.005) / kGravity;
    EXPECT_NEAR(r.roll, roll, tol) << tilt;
    EXPECT_NEAR(r.pitch, pitch, tol) << tilt;
    EXPECT_NEAR(r.gravity_error, g.ba.dot(R.transpose() * Eigen::Vector3d::UnitZ()), 0.01);
  }
}

TEST(StaticInitializer, ReportsWhenTheRobotNeverRests) {
  Sim s = Simulate(2.0, 0.0);
  s.imu.erase(s.imu.begin(), s.imu.begin() + 2 * 200 + 200);  // drop the rest and a second more
  s.imu.resize(8 * 200);                                      // only flight
  StaticInitResult r;
  const Status st = FindStaticInit(s.imu, StaticInitConfig(), &r);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("no still window"), std::string::npos) << st.message();
  EXPECT_FALSE(FindStaticInit({}, StaticInitConfig(), &r).ok());
}

// The zero-velocity detector: still during the rest, not once the robot flies (the
// straight-tube flight's take-off, cruise with oscillation and yaw wobble, hover and
// landing), false where the samples do not cover the interval.
TEST(StaticInitializer, StillnessOverAnIntervalIsTheRestOnly) {
  const Sim s = Simulate(2.0, 0.0);
  const StaticInitConfig c;
  int still_in_rest = 0, still_in_flight = 0, flight = 0;
  for (int64_t t = 500'000'000; t + 100'000'000 <= s.imu.back().t_ns; t += 100'000'000) {
    const bool still = ImuStillOver(s.imu, t - 500'000'000, t + 100'000'000, c);
    const bool rest = t + 100'000'000 <= 2'000'000'000LL;  // rest_before 2 s
    if (rest) {
      still_in_rest += still;
    } else if (t - 500'000'000 >= 2'500'000'000LL) {  // clear of the take-off's start
      ++flight;
      // The rest after landing is still too: count only airborne times.
      const GroundTruthState& g = s.gt[t / 5'000'000];
      if (g.v_W.norm() > 0.05) still_in_flight += still;
    }
  }
  EXPECT_EQ(still_in_rest, 15);  // every interval inside the rest
  EXPECT_GT(flight, 150);
  EXPECT_EQ(still_in_flight, 0);
  // Not covered by samples: before the stream, beyond it, empty.
  EXPECT_FALSE(ImuStillOver(s.imu, -100'000'000, 400'000'000, c));
  EXPECT_FALSE(ImuStillOver(s.imu, s.imu.back().t_ns - 100, s.imu.back().t_ns + 100, c));
  EXPECT_FALSE(ImuStillOver({}, 0, 1, c));
}

// A steady turn in place (yaw at 0.12 rad/s, ~7 deg/s, as the simulated multirotor turns at
// the gate) has no more gyro spread than rest: only the rotation-rate test against the gyro
// bias tells the two apart. Rest passes it with a bias estimate a few mrad/s off.
TEST(StaticInitializer, ASteadyTurnIsNotStillAgainstTheGyroBias) {
  const Eigen::Vector3d bg(1.6e-3, -0.7e-3, 0.4e-3);
  std::mt19937 rng(7);
  std::normal_distribution<double> n01;
  auto stream = [&](double yaw_rate) {
    std::vector<ImuSample> imu;
    for (int i = 0; i <= 200; ++i) {  // 1 s at 200 Hz, the simulator's noise per sample
      ImuSample m;
      m.t_ns = i * 5'000'000LL;
      m.acc =
          Eigen::Vector3d(0, 0, kGravity) + 0.028 * Eigen::Vector3d(n01(rng), n01(rng), n01(rng));
      m.gyro = bg + Eigen::Vector3d(0, 0, yaw_rate) +
               0.0024 * Eigen::Vector3d(n01(rng), n01(rng), n01(rng));
      imu.push_back(m);
    }
    return imu;
  };
  const StaticInitConfig c;
  const std::vector<ImuSample> turn = stream(0.12), rest = stream(0.0);
  EXPECT_TRUE(ImuStillOver(turn, 0, 1'000'000'000, c));  // the spread test alone is fooled
  EXPECT_FALSE(ImuStillOver(turn, 0, 1'000'000'000, c, &bg, 0.01));
  EXPECT_TRUE(ImuStillOver(rest, 0, 1'000'000'000, c, &bg, 0.01));
  const Eigen::Vector3d off = bg + Eigen::Vector3d(3e-3, -3e-3, 3e-3);
  EXPECT_TRUE(ImuStillOver(rest, 0, 1'000'000'000, c, &off, 0.01));
  // A turn at 0.6 deg/s is still to a 0.01 rad/s test, at 1.2 deg/s it is not.
  EXPECT_TRUE(ImuStillOver(stream(0.008), 0, 1'000'000'000, c, &bg, 0.01));
  EXPECT_FALSE(ImuStillOver(stream(0.02), 0, 1'000'000'000, c, &bg, 0.01));
}

}  // namespace
}  // namespace tunnelsam

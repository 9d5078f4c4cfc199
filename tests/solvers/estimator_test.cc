// The estimator's streaming API on bad input: out-of-order and non-finite IMU samples and
// out-of-order scans are errors (not used), empty and tunnel-less scans are logged skips
// with a reason, scans wait for the IMU to cover their sweep, and nothing initialises
// without a still interval. (Accuracy on simulated flights: tests/apps/odometry_test.cc.)
#include "solvers/estimator.h"

#include <gtest/gtest.h>

#include <random>

namespace tunnelsam {
namespace {

ImuSample Still(int64_t t_ns) {
  ImuSample s;
  s.t_ns = t_ns;
  s.acc = Eigen::Vector3d(0, 0, 9.81);
  s.gyro = Eigen::Vector3d::Zero();
  return s;
}

TEST(Estimator, BadInputIsAnErrorOrALoggedSkip) {
  Estimator est{EstimatorConfig{}, ImuCalibration{}, LidarCalibration{}};
  EXPECT_FALSE(est.LatestState().has_value());
  for (int i = 0; i < 600; ++i) ASSERT_TRUE(est.AddImu(Still(int64_t(i) * 5'000'000)).ok());
  EXPECT_FALSE(est.AddImu(Still(100'000'000)).ok());  // out of order
  ImuSample nan = Still(3'000'000'000);
  nan.acc.x() = std::nan("");
  EXPECT_FALSE(est.AddImu(nan).ok());
  // Finite but not a measurement (a corrupt CSV line gave -1e308 rad/s; the window then
  // allocated without bound): beyond imu.max_gyro / max_accel, skipped.
  ImuSample huge = Still(3'000'000'000);
  huge.gyro.x() = -1e308;
  Status st = est.AddImu(huge);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("max_gyro"), std::string::npos) << st.message();
  huge = Still(3'000'000'000);
  huge.acc.z() = 2001;
  EXPECT_FALSE(est.AddImu(huge).ok());
  huge.acc.z() = 1999;  // a hard landing's spike is still used
  EXPECT_TRUE(est.AddImu(huge).ok());

  LidarScan empty;
  empty.t_ns = 2'000'000'000;
  ASSERT_TRUE(est.AddLidarScan(empty).ok());
  LidarScan noise;  // random points: no tunnel
  noise.t_ns = 2'500'000'000;
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-5, 5);
  for (int i = 0; i < 3000; ++i) {
    LidarPoint p;
    p.p = Eigen::Vector3f(u(rng), u(rng), u(rng));
    p.ring = i % 16;
    p.t = 0;
    noise.points.push_back(p);
  }
  ASSERT_TRUE(est.AddLidarScan(noise).ok());
  EXPECT_FALSE(est.AddLidarScan(empty).ok());  // older than the last scan
  LidarScan late = noise;
  late.t_ns = 2'950'000'000;  // its sweep ends after the IMU: waits
  ASSERT_TRUE(est.AddLidarScan(late).ok());
  std::vector<ScanReport> reps = est.TakeReports();
  ASSERT_EQ(reps.size(), 2u);
  EXPECT_NE(reps[0].skipped.find("empty"), std::string::npos) << reps[0].skipped;
  EXPECT_FALSE(reps[1].keyframe);
  EXPECT_FALSE(reps[1].skipped.empty());
  EXPECT_FALSE(est.initialised());  // a scan without a tunnel does not start the map
  est.Flush();
  reps = est.TakeReports();
  ASSERT_EQ(reps.size(), 1u);
  EXPECT_NE(reps[0].skipped.find("IMU"), std::string::npos) << reps[0].skipped;
  BatchReport br;
  EXPECT_FALSE(est.SolveBatch(&br).ok());  // nothing to solve: an error, not a crash
}

// A single-sample spike is dropped (imu.spike_gyro / spike_accel), a step is not; a sample
// or a scan stamped far ahead of its successor is dropped instead of refusing every later one.
TEST(Estimator, SpikesAndStampsAheadOfTheirSuccessorsAreDropped) {
  Estimator est{EstimatorConfig{}, ImuCalibration{}, LidarCalibration{}};
  int64_t t = 0;
  auto add = [&](ImuSample s) {
    s.t_ns = t;
    t += 5'000'000;
    return est.AddImu(s).ok();
  };
  for (int i = 0; i < 100; ++i) ASSERT_TRUE(add(Still(0)));
  ImuSample spike = Still(0);
  spike.gyro.y() = 20;  // 0.1 rad in one sample
  ASSERT_TRUE(add(spike));
  ASSERT_TRUE(add(Still(0)));
  ASSERT_TRUE(add(Still(0)));
  EXPECT_EQ(est.imu_spikes(), 1);
  spike.acc.z() = 9.81 * 40;
  spike.gyro.setZero();
  ASSERT_TRUE(add(spike));
  ASSERT_TRUE(add(Still(0)));
  EXPECT_EQ(est.imu_spikes(), 2);
  ImuSample step = Still(0);
  step.gyro.x() = 12;  // a step: the next sample agrees with it
  ASSERT_TRUE(add(step));
  ASSERT_TRUE(add(step));
  ASSERT_TRUE(add(Still(0)));
  EXPECT_EQ(est.imu_spikes(), 2);
  // A stamp 5 s ahead, then the stream goes on: only that sample is lost.
  ImuSample ahead = Still(t + 5'000'000'000);
  ASSERT_TRUE(est.AddImu(ahead).ok());
  for (int i = 0; i < 20; ++i) EXPECT_TRUE(add(Still(0))) << i;
  // Two scans stamped 5 s ahead (beyond the IMU), then scans in order: all of those used.
  const int64_t t_scan = t - 200'000'000;
  LidarScan scan;
  scan.t_ns = t_scan;
  ASSERT_TRUE(est.AddLidarScan(scan).ok());
  scan.t_ns = t_scan + 5'000'000'000;
  ASSERT_TRUE(est.AddLidarScan(scan).ok());
  scan.t_ns += 100'000'000;
  ASSERT_TRUE(est.AddLidarScan(scan).ok());
  scan.t_ns = t_scan + 100'000'000;
  EXPECT_TRUE(est.AddLidarScan(scan).ok());
  scan.t_ns = t_scan + 50'000'000;  // behind a scan that is not ahead of the IMU: refused
  EXPECT_FALSE(est.AddLidarScan(scan).ok());
  for (int i = 0; i < 60; ++i) ASSERT_TRUE(add(Still(0)));
  est.Flush();
  std::vector<int64_t> reported;
  for (const ScanReport& r : est.TakeReports()) reported.push_back(r.t_ns);
  EXPECT_EQ(reported, (std::vector<int64_t>{t_scan, t_scan + 100'000'000}));
}

TEST(Estimator, DoesNotInitialiseWithoutAStillInterval) {
  Estimator est{EstimatorConfig{}, ImuCalibration{}, LidarCalibration{}};
  std::mt19937 rng(1);
  std::normal_distribution<double> n(0, 2.0);
  for (int i = 0; i < 600; ++i) {
    ImuSample s = Still(int64_t(i) * 5'000'000);
    s.acc += Eigen::Vector3d(n(rng), n(rng), n(rng));  // shaking
    ASSERT_TRUE(est.AddImu(s).ok());
  }
  LidarScan scan;
  scan.t_ns = 2'000'000'000;
  LidarPoint p;
  p.p = Eigen::Vector3f(1, 0, 0);
  scan.points.push_back(p);
  ASSERT_TRUE(est.AddLidarScan(scan).ok());
  const std::vector<ScanReport> reps = est.TakeReports();
  ASSERT_EQ(reps.size(), 1u);
  EXPECT_NE(reps[0].skipped.find("not initialised"), std::string::npos) << reps[0].skipped;
}

}  // namespace
}  // namespace tunnelsam

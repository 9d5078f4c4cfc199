// The estimator on a simulated flight whose sensor streams are corrupted at random while it
// flies (after initialisation, with a map): IMU samples with NaNs, absurd values, spikes,
// zeroed accelerometers, stamps out of order or jumping ahead; scans emptied, cut to a few
// points, filled with noise, collapsed onto one point, scaled, flattened, stamped out of
// order or ahead, with non-finite coordinates or point times outside the sweep. Every call
// must return (an error is fine), whatever the estimator then holds must be finite (the
// latest state, every keyframe, the map, the batch, which may refuse with an error), and the
// odometry must fly on to the end. No crash on any input.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "solvers/estimator.h"
#include "tests/sim_flight.h"

namespace tunnelsam {
namespace {

struct Streams {
  std::vector<ImuSample> imu;
  std::vector<LidarScan> scans;
};

Streams CleanStreams(const test::SimFlight& f) {
  Streams out;
  out.imu = test::SimulateImuSamples(f);
  for (int i = 0; i + 1 < static_cast<int>(f.traj->duration() * 10); ++i) {
    out.scans.push_back(SimulateLidarScan(f.scene, *f.traj, f.rig.lidar, LidarSimConfig(), 0.1 * i,
                                          std::llround(0.1 * i * 1e9), 7 + i));
  }
  return out;
}

void CorruptImu(std::mt19937_64& rng, ImuSample* s) {
  switch (rng() % 8) {
    case 0:
      s->acc[rng() % 3] = std::nan("");
      break;
    case 1:
      s->gyro[rng() % 3] = (rng() % 2 ? 1 : -1) * 1e300;
      break;
    case 2:
      s->acc *= 50;  // a crash landing's spike
      break;
    case 3:
      s->t_ns -= 300'000'000;  // out of order
      break;
    case 4:
      s->gyro[rng() % 3] += 20;  // a rate the IMU can report
      break;
    case 5:
      s->acc.setZero();  // free fall
      break;
    case 6:
      s->t_ns = std::numeric_limits<int64_t>::min();
      break;
    default:
      s->t_ns += 5'000'000'000;  // a stamp jumping ahead
  }
}

LidarScan CorruptScan(std::mt19937_64& rng, const LidarScan& in) {
  LidarScan s = in;
  std::uniform_real_distribution<float> u(-6, 6);
  switch (rng() % 10) {
    case 0:
      s.points.clear();
      break;
    case 1:
      s.points.resize(std::min<size_t>(s.points.size(), 1 + rng() % 12));
      break;
    case 2:
      for (LidarPoint& p : s.points) p.p = Eigen::Vector3f(u(rng), u(rng), u(rng));
      break;
    case 3:
      for (LidarPoint& p : s.points) p.p = Eigen::Vector3f(1, 0.5f, 0.2f);
      break;
    case 4:
      for (LidarPoint& p : s.points) p.p *= 30;  // beyond max_range
      break;
    case 5:
      s.t_ns -= 250'000'000;  // older than the last scan
      break;
    case 6:
      for (size_t i = 0; i < s.points.size(); i += 3) s.points[i].p.x() = std::nanf("");
      break;
    case 7:
      for (LidarPoint& p : s.points) p.t = (rng() % 2 ? -1.0f : 1.0f) * 1e6f;
      break;
    case 8:
      for (LidarPoint& p : s.points) p.p.z() = 0.0f;  // a flat plane (an open floor)
      break;
    default:
      s.t_ns += 5'000'000'000;  // a jump ahead of the IMU
  }
  return s;
}

bool Finite(const KeyframeEstimate& k) {
  return k.T_W_B.p.allFinite() && k.T_W_B.q.coeffs().allFinite() && k.v_W.allFinite() &&
         k.T_W_B_realtime.p.allFinite();
}

// The keyframes' position error against the truth (aligned at the first keyframe), along
// the true tube and across it [m RMS].
struct Errors {
  double axial = 0, cross = 0;
};
Errors PositionErrors(const test::SimFlight& f, const std::vector<KeyframeEstimate>& kfs) {
  const Pose T = f.traj->At(kfs.front().t_ns * 1e-9).T_W_B * kfs.front().T_W_B.Inverse();
  Errors r;
  for (const KeyframeEstimate& k : kfs) {
    const Eigen::Vector3d p = f.traj->At(k.t_ns * 1e-9).T_W_B.p;
    const Eigen::Vector3d e = (T * k.T_W_B).p - p;
    const Eigen::Vector3d t = f.scene.spine().ClosestPoint(p).tangent;
    r.axial += e.dot(t) * e.dot(t);
    r.cross += (e - e.dot(t) * t).squaredNorm();
  }
  r.axial = std::sqrt(r.axial / kfs.size());
  r.cross = std::sqrt(r.cross / kfs.size());
  return r;
}

// What the estimator is fed: 20 s center-hill, corruptions from t = 4 s (after the still
// start). Run 0 is clean, the reference; runs 1-4 corrupt 0.2-0.8 % of the IMU samples and
// 5-20 % of the scans. Measured (2026-12-25): clean 173 keyframes, axial / cross-section RMS
// 1.8 / 3.2 cm (world frame); corrupted 149-168 keyframes, 1.4-18 / 2.9-3.4 cm, 2-7 spikes
// dropped each. Before the spike filter and the stamp checks every corrupted run was given
// up between 6 and 15 s ("left the tunnel" / "left its map").
TEST(EstimatorFuzz, CorruptedStreamsInFlightNeverCrashOrLeaveNonFiniteState) {
  const auto f = test::MakeSimFlight("center-hill", 20);
  const Streams clean = CleanStreams(*f);
  ASSERT_GT(clean.scans.size(), 100u);
  int errors = 0;
  size_t clean_keyframes = 0;
  Errors clean_errors;
  int64_t clean_end = 0;
  for (uint64_t run = 0; run <= 4; ++run) {
    SCOPED_TRACE("run " + std::to_string(run));
    std::mt19937_64 rng(run);
    Estimator est(EstimatorConfig(), f->rig.imu, f->rig.lidar);
    size_t next_imu = 0;
    const double p_imu = 0.002 * static_cast<double>(run), p_scan = 0.05 * static_cast<double>(run);
    for (size_t i = 0; i < clean.scans.size(); ++i) {
      const bool flying = clean.scans[i].t_ns > 4'000'000'000;
      while (next_imu < clean.imu.size() && clean.imu[next_imu].t_ns <= clean.scans[i].t_ns) {
        ImuSample s = clean.imu[next_imu++];
        if (flying && std::uniform_real_distribution<>(0, 1)(rng) < p_imu) CorruptImu(rng, &s);
        if (!est.AddImu(s).ok()) ++errors;
      }
      const bool bad = flying && std::uniform_real_distribution<>(0, 1)(rng) < p_scan;
      if (!est.AddLidarScan(bad ? CorruptScan(rng, clean.scans[i]) : clean.scans[i]).ok()) {
        ++errors;
      }
      if (const auto st = est.LatestState()) {
        ASSERT_TRUE(Finite(*st)) << "at scan " << i;
      }
    }
    est.Flush();
    est.TakeReports();
    const std::vector<KeyframeEstimate> kfs = est.Keyframes();
    ASSERT_FALSE(kfs.empty());
    for (const KeyframeEstimate& k : kfs) ASSERT_TRUE(Finite(k)) << k.t_ns;
    for (const Knot& k : est.map().knots()) {
      ASSERT_TRUE(k.r.allFinite() && k.t.allFinite() && std::isfinite(k.rho));
    }
    const Errors e = PositionErrors(*f, kfs);
    std::printf(
        "run %d: %zu keyframes, last at %.1f s, lost '%s', %d IMU spikes dropped, "
        "axial / cross-section RMS %.3f / %.4f m\n",
        int(run), kfs.size(), kfs.back().t_ns * 1e-9, est.lost().c_str(), est.imu_spikes(), e.axial,
        e.cross);
    EXPECT_EQ(est.lost(), "");
    if (run == 0) {
      clean_keyframes = kfs.size();
      clean_errors = e;
      clean_end = kfs.back().t_ns;
      EXPECT_EQ(est.imu_spikes(), 0);  // no false spike on a clean stream
    } else {
      EXPECT_GE(kfs.back().t_ns, clean_end - 500'000'000);  // the odometry goes on to the end
      EXPECT_GE(kfs.size(), 0.7 * clean_keyframes);
      EXPECT_LT(e.cross, 1.25 * clean_errors.cross);
      // Along the axis only the IMU (and the gate) measure the motion; each undetected
      // corrupt sample (a zeroed accelerometer) kicks the speed.
      EXPECT_LT(e.axial, 0.3);
    }
    BatchReport br;
    if (est.SolveBatch(&br).ok()) {
      for (const KeyframeEstimate& k : est.Keyframes()) ASSERT_TRUE(Finite(k)) << k.t_ns;
    }
  }
  EXPECT_GT(errors, 10);  // the corruptions reached the estimator's checks
}

}  // namespace
}  // namespace tunnelsam

// The factor builder on a simulated flight: keyframes per lidar scan, IMU between them,
// cylinder residuals against the true (held) map. From perturbed initial poses a batch
// solve (SuiteSparse) recovers the cross-section position and attitude; with the cylinder
// family switched off it does not (the ablation switch acts). The gauge is a position + yaw
// prior on the first keyframe.
#include "solvers/factor_builder.h"

#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include "core/geometry/so3.h"
#include "datasets/imu_simulator.h"
#include "datasets/lidar_simulator.h"
#include "datasets/scene.h"
#include "datasets/simulator.h"
#include "frontends/lidar/knot_fitter.h"
#include "tests/sim_flight.h"

namespace tunnelsam {
namespace {

struct Flight {
  std::unique_ptr<test::SimFlight> sim;
  std::vector<ImuSample> imu;
  std::vector<ProcessedScan> scans;             // one per keyframe
  std::vector<std::vector<PointLabel>> labels;  // the knot fitter's, per scan
  std::vector<double> times;
};

const Flight& TheFlight() {
  static const Flight* f = [] {
    auto* fl = new Flight;
    fl->sim = test::MakeSimFlight("straight", 20);
    const test::SimFlight& sf = *fl->sim;
    fl->imu = test::SimulateImuSamples(sf);
    LidarSimConfig lc;
    lc.azimuth_step_deg = 0.4;
    for (int k = 0; k <= 30; ++k) {  // 3 s of cruise, a keyframe per scan
      const double t = 5.0 + 0.1 * k;
      const LidarScan raw = SimulateLidarScan(sf.scene, *sf.traj, sf.rig.lidar, lc, t,
                                              int64_t(std::llround(t * 1e9)), 10 + k);
      const ScanMotion m = test::TrueScanMotion(*sf.traj, sf.rig.lidar, t);
      ProcessedScan p;
      EXPECT_TRUE(PreprocessScan(raw, sf.rig.lidar, LidarPreprocessConfig(), &m, &p).ok());
      KnotFitResult r;
      EXPECT_TRUE(FitTunnelKnots(p, KnotFitConfig(), nullptr, &r).ok());
      fl->labels.push_back(r.labels);
      fl->scans.push_back(std::move(p));
      fl->times.push_back(t);
    }
    return fl;
  }();
  return *f;
}

ImuNoise NoiseOf(const ImuCalibration& c) {
  ImuNoise n;
  n.acc_noise = c.accelerometer_noise_density;
  n.gyro_noise = c.gyroscope_noise_density;
  n.acc_walk = std::max(1e-6, c.accelerometer_random_walk);
  n.gyro_walk = std::max(1e-7, c.gyroscope_random_walk);
  return n;
}

struct Errors {
  double lateral = 0, vertical = 0, yaw_deg = 0, roll_deg = 0, pitch_deg = 0, axial = 0;  // worst
};

Errors SolveBatch(const FactorsConfig& fc, int* cylinder_blocks) {
  const Flight& f = TheFlight();
  const test::SimFlight& sf = *f.sim;
  const KnotChain& truth = sf.scene.spine();
  StateStore store;
  for (int id = truth.front_id(); id <= truth.back_id(); ++id) {
    EXPECT_TRUE(store.AddKnot(id, truth.knot(id), nullptr).ok());
  }
  const ImuNoise noise = NoiseOf(sf.rig.imu);
  FactorBuilder builder(fc, noise, sf.rig.lidar.T_lidar_imu.Inverse(), truth.config());
  ceres::Problem::Options po;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  for (const auto& [id, ks] : store.knots()) {
    builder.AddKnotBlock(&problem, ks.get());
    problem.SetParameterBlockConstant(ks->block);  // the true map, held
  }
  std::vector<KeyframeState*> kfs;
  for (size_t k = 0; k < f.times.size(); ++k) {
    KeyframeState* kf = nullptr;
    EXPECT_TRUE(store.AddKeyframe(int64_t(std::llround(f.times[k] * 1e9)), &kf).ok());
    const MavState s = sf.traj->At(f.times[k]);
    Pose T = s.T_W_B;
    if (k > 0) {  // perturbed: 6 cm across, 4 cm up, 2 deg yaw, 1 deg roll
      const Eigen::Matrix3d A = truth.FrameA(truth.ClosestPoint(T.p).u);
      T.p += 0.06 * A.col(1) + 0.04 * A.col(2);
      T.q = Eigen::Quaterniond(Eigen::AngleAxisd(2 * M_PI / 180, Eigen::Vector3d::UnitZ())) * T.q *
            Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 180, Eigen::Vector3d::UnitX()));
    }
    kf->SetPose(T);
    kf->SetVelocity(s.v_W);
    builder.AddKeyframeBlocks(&problem, kf);
    kfs.push_back(kf);
  }
  problem.SetParameterBlockConstant(kfs.front()->pose);  // gauge
  ProblemSink sink(&problem);
  *cylinder_blocks = 0;
  for (size_t k = 0; k < kfs.size(); ++k) {
    if (k > 0) {
      ImuPreintegration pim(noise, kfs[k - 1]->Bias());
      EXPECT_TRUE(pim.IntegrateInterval(f.imu, kfs[k - 1]->t_ns, kfs[k]->t_ns).ok());
      builder.AddImu(&sink, kfs[k - 1], kfs[k], pim);
    }
    const ScanAssociationStats st =
        builder.AddScan(&sink, kfs[k], f.scans[k], &store, 300, &f.labels[k]);
    *cylinder_blocks += st.added;
  }
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;  // SuiteSparse
  so.max_num_iterations = 30;
  so.num_threads = 1;
  ceres::Solver::Summary sum;
  ceres::Solve(so, &problem, &sum);
  EXPECT_TRUE(sum.IsSolutionUsable()) << sum.BriefReport();
  Errors e;
  for (size_t k = 0; k < kfs.size(); ++k) {
    const Pose est = kfs[k]->T_W_B(), gt = sf.traj->At(f.times[k]).T_W_B;
    const SpinePoint sp = truth.ClosestPoint(gt.p);
    const Eigen::Vector3d d = truth.FrameA(sp.u).transpose() * (est.p - gt.p);
    const Eigen::Vector3d re = truth.LocalAttitude(sp.s, est.q.toRotationMatrix());
    const Eigen::Vector3d rt = truth.LocalAttitude(sp.s, gt.q.toRotationMatrix());
    e.axial = std::max(e.axial, std::abs(d.x()));
    e.lateral = std::max(e.lateral, std::abs(d.y()));
    e.vertical = std::max(e.vertical, std::abs(d.z()));
    e.roll_deg =
        std::max(e.roll_deg, std::abs(std::remainder(re.x() - rt.x(), 2 * M_PI)) * 180 / M_PI);
    e.pitch_deg =
        std::max(e.pitch_deg, std::abs(std::remainder(re.y() - rt.y(), 2 * M_PI)) * 180 / M_PI);
    e.yaw_deg =
        std::max(e.yaw_deg, std::abs(std::remainder(re.z() - rt.z(), 2 * M_PI)) * 180 / M_PI);
  }
  std::printf(
      "%s: %d cylinder residuals, %s\n  worst: lateral %.2f cm, vertical %.2f cm, axial "
      "%.2f cm, yaw %.3f deg, roll %.3f deg, pitch %.3f deg\n",
      fc.cylinder.enabled ? "lidar + IMU" : "IMU only", *cylinder_blocks, sum.BriefReport().c_str(),
      100 * e.lateral, 100 * e.vertical, 100 * e.axial, e.yaw_deg, e.roll_deg, e.pitch_deg);
  return e;
}

TEST(FactorBuilder, BatchRecoversTheCrossSectionAndAttitude) {
  int blocks = 0;
  const Errors e = SolveBatch(FactorsConfig(), &blocks);
  EXPECT_GT(blocks, 31 * 200);
  EXPECT_LT(e.lateral, 0.01);
  EXPECT_LT(e.vertical, 0.01);
  EXPECT_LT(e.yaw_deg, 0.3);
  EXPECT_LT(e.roll_deg, 0.3);
  EXPECT_LT(e.pitch_deg, 0.3);
  // The lidar has no axial information in a straight tube: the axial position follows the
  // IMU, and the IMU's double integration sees the remaining pitch error as gravity
  // leakage, 0.5 g sin(0.11 deg) (3 s)^2 = 8.5 cm at worst (measured 4.2 cm).
  EXPECT_LT(e.axial, 0.05);
}

TEST(FactorBuilder, SwitchingTheCylinderFamilyOffRemovesItsInformation) {
  FactorsConfig fc;
  fc.cylinder.enabled = false;
  int blocks = 0;
  const Errors e = SolveBatch(fc, &blocks);
  EXPECT_EQ(blocks, 0);
  EXPECT_GT(e.lateral, 0.03);  // the perturbation stays: the IMU cannot see the wall
}

}  // namespace
}  // namespace tunnelsam

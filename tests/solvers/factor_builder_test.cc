// The factor builder on a simulated flight: keyframes per lidar scan, IMU between them,
// cylinder residuals against the true (held) map. From perturbed initial poses a batch
// solve (SuiteSparse) recovers the cross-section position and attitude; with the cylinder
// family switched off it does not (the ablation switch acts). The gauge is a position + yaw
// prior on the first keyframe.
#include "solvers/factor_builder.h"

#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include "core/geometry/so3.h"
#include "datasets/analytic_spine.h"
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

// Collects what a builder adds, to look at its information.
class CollectSink final : public FactorSink {
 public:
  void Add(ceres::CostFunction* cost, ceres::LossFunction* loss,
           const std::vector<double*>& blocks) override {
    costs.emplace_back(cost);
    delete loss;
    this->blocks.push_back(blocks);
  }
  std::vector<std::unique_ptr<ceres::CostFunction>> costs;
  std::vector<std::vector<double*>> blocks;
};

// A scan of exact points on the map's own surface (rings every 0.25 m over +-4 m around the
// pose at arc length s0, every 15 deg; sigma 1 cm) with the pose on the spine looking along
// it; the cylinder residuals' information on the pose's position (3 x 3, world, knots held).
Eigen::Matrix3d ScanPositionInformation(const KnotChain& chain, double s0, const FactorsConfig& fc,
                                        Eigen::Vector3d* axis) {
  StateStore store;
  for (int id = chain.front_id(); id <= chain.back_id(); ++id) {
    EXPECT_TRUE(store.AddKnot(id, chain.knot(id), nullptr).ok());
  }
  KeyframeState* kf = nullptr;
  EXPECT_TRUE(store.AddKeyframe(1, &kf).ok());
  const double u0 = chain.ParameterAtArcLength(s0);
  const Pose T_W_B(chain.FrameA(u0), chain.Position(u0));
  kf->SetPose(T_W_B);
  *axis = chain.Tangent(u0);
  std::vector<ScanPoint> points;
  for (double ds = -4; ds <= 4.001; ds += 0.25) {
    const double u = chain.ParameterAtArcLength(s0 + ds);
    const Eigen::Matrix3d A = chain.FrameA(u);
    for (int k = 0; k < 24; ++k) {
      const double phi = k * M_PI / 12;
      ScanPoint p;
      p.p_L = T_W_B.Inverse() * (chain.Position(u) + chain.Radius(u) * (std::cos(phi) * A.col(1) +
                                                                        std::sin(phi) * A.col(2)));
      p.cov = 1e-4 * Eigen::Matrix3d::Identity();
      points.push_back(p);
    }
  }
  FactorBuilder builder(fc, ImuNoise(), Pose(), chain.config());
  KnotChain c(chain.config());
  int offset = 0;
  EXPECT_TRUE(ChainFromStore(store, chain.config(), &c, &offset).ok());
  std::vector<PointAssociation> assoc = builder.Associate(*kf, points, c, nullptr);
  for (PointAssociation& a : assoc) a.segment += offset;
  CollectSink sink;
  EXPECT_EQ(builder.AddCylinder(&sink, kf, points, assoc, &store), int(points.size()));
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  for (size_t i = 0; i < sink.costs.size(); ++i) {
    const int m = sink.costs[i]->num_residuals();
    std::vector<double> r(m), J(7 * m);
    double* jac[3] = {J.data(), nullptr, nullptr};
    EXPECT_TRUE(sink.costs[i]->Evaluate(sink.blocks[i].data(), r.data(), jac));
    const Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, 7, Eigen::RowMajor>> M(J.data(), m,
                                                                                        7);
    H += M.leftCols<3>().transpose() * M.leftCols<3>();
  }
  return H;
}

// factors.cylinder_degenerate_sigma (Zhang et al.'s degeneracy): in a straight tube whose
// estimated map has the kind of radius ripple the window's knots carry (+-0.3 mm between
// knots), the scan's cylinder residuals claim an axial sigma of decimetres that no
// straight tube can give; the builder removes that direction and keeps the cross-section's
// information exactly. Across the transition from straight into a bend the axial
// information is geometry, centimetres per scan, and stays.
TEST(FactorBuilder, ADegenerateDirectionOfAScanCarriesNoCylinderInformation) {
  MapConfig cfg;
  cfg.chord = 0.5;
  AnalyticSpine straight(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX());
  straight.AddStraight(12);
  KnotChain rippled(cfg);
  ASSERT_TRUE(straight
                  .ToKnotChain(
                      cfg, [](double s) { return 1.5 + 3e-4 * std::cos(2 * M_PI * s); }, &rippled)
                  .ok());
  FactorsConfig off;
  off.cylinder_degenerate_sigma = 0;
  const FactorsConfig on;  // the default, 0.2 m
  Eigen::Vector3d axis;
  const Eigen::Matrix3d H_off = ScanPositionInformation(rippled, 6.1, off, &axis);
  const Eigen::Matrix3d H_on = ScanPositionInformation(rippled, 6.1, on, &axis);
  const double axial_off = axis.dot(H_off * axis), axial_on = axis.dot(H_on * axis);
  std::printf("straight, rippled map: axial information %.3g m^-2 (sigma %.2f m), projected %.3g\n",
              axial_off, 1 / std::sqrt(axial_off), axial_on);
  EXPECT_GT(axial_off, 1.0);  // the ripple's false information ...
  EXPECT_LT(axial_off, 1 / (on.cylinder_degenerate_sigma * on.cylinder_degenerate_sigma));
  EXPECT_LT(axial_on, 1e-9 * H_off.trace());  // ... removed
  const Eigen::Matrix3d across = Eigen::Matrix3d::Identity() - axis * axis.transpose();
  EXPECT_LT((across * (H_on - H_off) * across).norm(), 1e-6 * H_off.norm());  // the rest kept

  AnalyticSpine bend(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX());
  bend.AddStraight(6);
  bend.AddArc(M_PI / 4, 5, Eigen::Vector3d(0, -1, 0));
  KnotChain bent(cfg);
  ASSERT_TRUE(bend.ToKnotChain(
                      cfg, [](double) { return 1.5; }, &bent)
                  .ok());
  const Eigen::Matrix3d B_off = ScanPositionInformation(bent, 6, off, &axis);
  const Eigen::Matrix3d B_on = ScanPositionInformation(bent, 6, on, &axis);
  const double bend_axial = axis.dot(B_on * axis);
  std::printf("transition into a 5 m bend: axial information %.3g m^-2 (sigma %.3f m)\n",
              bend_axial, 1 / std::sqrt(bend_axial));
  EXPECT_GT(bend_axial, 1 / (on.cylinder_degenerate_sigma * on.cylinder_degenerate_sigma));
  EXPECT_LT((B_on - B_off).norm(), 1e-12 * B_off.norm());
}

}  // namespace
}  // namespace tunnelsam

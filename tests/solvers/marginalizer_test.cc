// Marginalisation on a real window (straight tube, 6 keyframes 0.1 s apart, IMU + cylinder
// residuals + knot chain, knots as variables): the prior left by dropping the oldest
// keyframe
//  * reproduces the marginal covariance of the kept blocks of the full problem,
//  * leads the reduced problem back to the full problem's solution, and
//  * adds no information along the 4-DoF gauge (world translation and yaw), the directions
//    IMU + tunnel map cannot observe — while it does along world roll (gravity) and, with
//    the gauge prior marginalised in, along the gauge.
#include "solvers/marginalizer.h"

#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include "datasets/imu_simulator.h"
#include "datasets/lidar_simulator.h"
#include "tests/sim_flight.h"

namespace tunnelsam {
namespace {

struct Window {
  std::unique_ptr<test::SimFlight> sim;
  std::vector<ImuSample> imu;
  std::vector<std::vector<ScanPoint>> points;
  std::vector<double> times;
  int knot_lo = 0, knot_hi = 0;
};

const Window& TheWindow() {
  static const Window* w = [] {
    auto* win = new Window;
    win->sim = test::MakeSimFlight("straight", 20);
    const test::SimFlight& sf = *win->sim;
    win->imu = test::SimulateImuSamples(sf);
    LidarSimConfig lc;
    lc.azimuth_step_deg = 0.8;
    const KnotChain& truth = sf.scene.spine();
    FactorBuilder fb(FactorsConfig(), ImuNoise(), sf.rig.lidar.T_lidar_imu.Inverse(),
                     truth.config());
    for (int k = 0; k < 6; ++k) {
      const double t = 5.0 + 0.1 * k;
      const LidarScan raw = SimulateLidarScan(sf.scene, *sf.traj, sf.rig.lidar, lc, t,
                                              int64_t(std::llround(t * 1e9)), 10 + k);
      const ScanMotion m = test::TrueScanMotion(*sf.traj, sf.rig.lidar, t);
      ProcessedScan p;
      EXPECT_TRUE(PreprocessScan(raw, sf.rig.lidar, LidarPreprocessConfig(), &m, &p).ok());
      KnotFitResult r;
      EXPECT_TRUE(FitTunnelKnots(p, KnotFitConfig(), nullptr, &r).ok());
      win->points.push_back(fb.SelectScanPoints(p, 60, &r.labels));
      win->times.push_back(t);
    }
    // Knots around the window (all variables: no constant anchors the gauge).
    const double u0 = truth.ClosestPoint(sf.traj->At(5.0).T_W_B.p).u;
    const double u1 = truth.ClosestPoint(sf.traj->At(5.5).T_W_B.p).u;
    win->knot_lo = static_cast<int>(std::floor(u0)) - 8;
    win->knot_hi = static_cast<int>(std::ceil(u1)) + 8;
    return win;
  }();
  return *w;
}

ImuNoise Noise() {
  ImuNoise n;
  n.acc_walk = 1e-3;
  n.gyro_walk = 1e-5;
  return n;
}

// The window's states, its builder and the associations (made once, at the truth).
struct WindowSetup {
  StateStore store;
  std::vector<KeyframeState*> kfs;
  std::vector<std::vector<PointAssociation>> assoc;
  std::unique_ptr<FactorBuilder> builder;
  std::vector<ImuPreintegration> pims;
};

void Build(WindowSetup* s, const FactorsConfig& fc = FactorsConfig()) {
  const Window& w = TheWindow();
  const test::SimFlight& sf = *w.sim;
  const KnotChain& truth = sf.scene.spine();
  for (int id = w.knot_lo; id <= w.knot_hi; ++id) {
    ASSERT_TRUE(s->store.AddKnot(id, truth.knot(id), nullptr).ok());
  }
  s->builder = std::make_unique<FactorBuilder>(fc, Noise(), sf.rig.lidar.T_lidar_imu.Inverse(),
                                               truth.config());
  KnotChain chain;
  int offset = 0;
  ASSERT_TRUE(ChainFromStore(s->store, truth.config(), &chain, &offset).ok());
  for (size_t k = 0; k < w.times.size(); ++k) {
    KeyframeState* kf = nullptr;
    ASSERT_TRUE(s->store.AddKeyframe(int64_t(std::llround(w.times[k] * 1e9)), &kf).ok());
    const MavState st = sf.traj->At(w.times[k]);
    kf->SetPose(st.T_W_B);
    kf->SetVelocity(st.v_W);
    s->kfs.push_back(kf);
    ScanAssociationStats stats;
    s->assoc.push_back(s->builder->Associate(*kf, w.points[k], chain, &stats));
    for (auto& a : s->assoc.back()) a.segment += offset;
    ASSERT_GT(stats.added, 30);
    if (k > 0) {
      ImuPreintegration pim(Noise(), s->kfs[k - 1]->Bias());
      ASSERT_TRUE(pim.IntegrateInterval(w.imu, s->kfs[k - 1]->t_ns, kf->t_ns).ok());
      s->pims.push_back(pim);
    }
  }
}

// The factors of keyframe k: its scan, the IMU to k + 1, optionally the gauge prior.
void AddKeyframeFactors(WindowSetup* s, size_t k, bool gauge, FactorSink* sink) {
  const Window& w = TheWindow();
  s->builder->AddCylinder(sink, s->kfs[k], w.points[k], s->assoc[k], &s->store);
  if (k + 1 < s->kfs.size()) s->builder->AddImu(sink, s->kfs[k], s->kfs[k + 1], s->pims[k]);
  if (gauge && k == 0) {
    const MavState st = TheWindow().sim->traj->At(TheWindow().times[0]);
    s->builder->AddGaugePrior(sink, s->kfs[0], st.T_W_B, 0.01, 0.01);
    s->builder->AddStatePrior(sink, s->kfs[0], st.v_W, ImuBias(), 0.1, 0.1, 0.01);
  }
}

void RegisterBlocks(WindowSetup* s, Marginalizer* m, bool hold_first_knot) {
  for (size_t k = 0; k < s->kfs.size(); ++k) {
    m->AddBlock(s->kfs[k]->pose, 7, s->builder->pose_manifold(), k == 0);
    m->AddBlock(s->kfs[k]->velocity, 3, nullptr, k == 0);
    m->AddBlock(s->kfs[k]->bias, 6, nullptr, k == 0);
  }
  for (auto& [id, ks] : s->store.knots()) {
    if (!hold_first_knot || id != s->store.knots().begin()->first) {
      m->AddBlock(ks->block, 7, s->builder->knot_manifold(), false);
    }
  }
}

ceres::Problem::Options ProblemOptions() {
  ceres::Problem::Options po;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  return po;
}

// A straight tube does not change when its knots slide along it: the first knot is held
// (the estimator's frozen map behind the window does the same) so the full problem has a
// unique solution.
void AddAllBlocks(WindowSetup* s, ceres::Problem* p, size_t first_kf) {
  for (size_t k = first_kf; k < s->kfs.size(); ++k) s->builder->AddKeyframeBlocks(p, s->kfs[k]);
  for (auto& [id, ks] : s->store.knots()) s->builder->AddKnotBlock(p, ks.get());
  p->SetParameterBlockConstant(s->store.knots().begin()->second->block);
}

void Solve(ceres::Problem* p) {
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_QR;
  so.max_num_iterations = 300;
  so.function_tolerance = 1e-14;
  so.gradient_tolerance = 1e-14;
  so.parameter_tolerance = 1e-14;
  ceres::Solver::Summary sum;
  ceres::Solve(so, p, &sum);
  ASSERT_TRUE(sum.IsSolutionUsable()) << sum.BriefReport();
}

// Dense tangent-space information of `p` over `blocks` (in that order).
Eigen::MatrixXd Information(ceres::Problem* p, const std::vector<double*>& blocks) {
  ceres::Problem::EvaluateOptions eo;
  eo.parameter_blocks = blocks;
  ceres::CRSMatrix crs;
  EXPECT_TRUE(p->Evaluate(eo, nullptr, nullptr, nullptr, &crs));
  Eigen::MatrixXd J = Eigen::MatrixXd::Zero(crs.num_rows, crs.num_cols);
  for (int r = 0; r < crs.num_rows; ++r) {
    for (int i = crs.rows[r]; i < crs.rows[r + 1]; ++i) J(r, crs.cols[i]) = crs.values[i];
  }
  return J.transpose() * J;
}

TEST(Marginalizer, PriorReproducesTheFullProblemsMarginalAndSolution) {
  WindowSetup s;
  // Without the cylinder residuals' degenerate-direction projection: it is anchored at the
  // state a block is built at (FactorBuilder::AddCylinder), and the full problem's blocks are
  // built before its solve, the marginaliser's after it, so the two would hold slightly
  // different functions (1e-8 of the information) that are not the marginaliser's error. The
  // gauge test below keeps the projection on.
  FactorsConfig fc;
  fc.cylinder_degenerate_sigma = 0;
  Build(&s, fc);
  // Full problem, solved from a perturbed start.
  ceres::Problem full(ProblemOptions());
  AddAllBlocks(&s, &full, 0);
  ProblemSink sink(&full);
  for (size_t k = 0; k < s.kfs.size(); ++k) AddKeyframeFactors(&s, k, true, &sink);
  s.builder->AddKnotChain(&sink, &s.store, KnotChainSigmas());
  for (size_t k = 1; k < s.kfs.size(); ++k) s.kfs[k]->pose[1] += 0.03;
  Solve(&full);

  Marginalizer m;
  RegisterBlocks(&s, &m, true);
  AddKeyframeFactors(&s, 0, true, &m);
  std::unique_ptr<MarginalizationPriorFactor> prior;
  std::vector<double*> prior_blocks;
  MarginalizationReport rep;
  ASSERT_TRUE(m.Compute(&prior, &prior_blocks, &rep).ok());
  ASSERT_TRUE(prior);
  EXPECT_EQ(rep.dropped_dim, 15);
  std::printf("prior: %d residual blocks, dropped %d, kept %d (rank %d)\n", rep.residual_blocks,
              rep.dropped_dim, rep.kept_dim, rep.rank);

  // (1) Marginal covariance of the kept blocks: full problem vs prior + remaining factors.
  std::vector<double*> order = prior_blocks;
  for (double* b : {s.kfs[0]->pose, s.kfs[0]->velocity, s.kfs[0]->bias}) order.push_back(b);
  std::vector<double*> rest;  // every other block of the full problem after them
  std::vector<double*> all;
  full.GetParameterBlocks(&all);
  for (double* b : all) {
    if (!full.IsParameterBlockConstant(b) &&
        std::find(order.begin(), order.end(), b) == order.end())
      order.push_back(b);
  }
  const Eigen::MatrixXd H_full = Information(&full, order);
  ceres::Problem reduced(ProblemOptions());
  AddAllBlocks(&s, &reduced, 1);
  ProblemSink rsink(&reduced);
  for (size_t k = 1; k < s.kfs.size(); ++k) AddKeyframeFactors(&s, k, false, &rsink);
  s.builder->AddKnotChain(&rsink, &s.store, KnotChainSigmas());
  reduced.AddResidualBlock(prior->Clone(), nullptr, prior_blocks);
  std::vector<double*> rorder = prior_blocks;
  for (double* b : order) {
    if (b != s.kfs[0]->pose && b != s.kfs[0]->velocity && b != s.kfs[0]->bias &&
        std::find(rorder.begin(), rorder.end(), b) == rorder.end()) {
      rorder.push_back(b);
    }
  }
  const Eigen::MatrixXd H_red = Information(&reduced, rorder);
  // Information of the kept blocks: the full problem's Schur complement over keyframe 0
  // (both sides from Ceres' own Problem::Evaluate, so the loss correction and tangent
  // Jacobians of the marginaliser are checked against Ceres).
  const int n = rep.kept_dim, d = rep.dropped_dim, rest_dim = H_red.rows() - n;
  ASSERT_EQ(H_full.rows(), n + d + rest_dim);
  // Reorder the full problem to [kept, rest, dropped] and eliminate the dropped part.
  std::vector<int> perm;
  for (int i = 0; i < n; ++i) perm.push_back(i);
  for (int i = n + d; i < H_full.rows(); ++i) perm.push_back(i);
  for (int i = n; i < n + d; ++i) perm.push_back(i);
  Eigen::MatrixXd P = Eigen::MatrixXd::Zero(H_full.rows(), H_full.rows());
  for (size_t i = 0; i < perm.size(); ++i) P(i, perm[i]) = 1;
  const Eigen::MatrixXd Hp = P * H_full * P.transpose();
  const int a = n + rest_dim;
  const Eigen::MatrixXd schur = Hp.topLeftCorner(a, a) - Hp.topRightCorner(a, d) *
                                                             Hp.bottomRightCorner(d, d).inverse() *
                                                             Hp.bottomLeftCorner(d, a);
  const double rel = (schur - H_red).norm() / schur.norm();
  std::printf(
      "information of the kept blocks, full problem's Schur complement vs prior + rest: "
      "relative difference %.2e\n",
      rel);
  EXPECT_LT(rel, 1e-9);
  // (2) The reduced problem, from a perturbed start, returns to the full solution.
  std::vector<std::vector<double>> solution;
  for (double* b : rorder) solution.emplace_back(b, b + reduced.ParameterBlockSize(b));
  double cost_star = 0, cost = 0;
  reduced.Evaluate(ceres::Problem::EvaluateOptions(), &cost_star, nullptr, nullptr, nullptr);
  for (size_t k = 1; k < s.kfs.size(); ++k) {
    s.kfs[k]->pose[1] += 0.02;
    s.kfs[k]->pose[2] -= 0.02;
  }
  Solve(&reduced);
  reduced.Evaluate(ceres::Problem::EvaluateOptions(), &cost, nullptr, nullptr, nullptr);
  double worst = 0, worst_cross = 0;
  for (size_t i = 0; i < rorder.size(); ++i) {
    for (int j = 0; j < reduced.ParameterBlockSize(rorder[i]); ++j) {
      worst = std::max(worst, std::abs(rorder[i][j] - solution[i][j]));
    }
  }
  for (size_t k = 1; k < s.kfs.size(); ++k) {
    for (int j : {1, 2}) {
      const size_t i = std::find(rorder.begin(), rorder.end(), s.kfs[k]->pose) - rorder.begin();
      worst_cross = std::max(worst_cross, std::abs(s.kfs[k]->pose[j] - solution[i][j]));
    }
  }
  std::printf(
      "reduced problem from 2.8 cm off: cost %.9e (at the full solution %.9e); worst "
      "parameter difference %.2e, keyframe y/z %.2e m\n",
      cost, cost_star, worst, worst_cross);
  EXPECT_LT(worst_cross, 1e-4);
  EXPECT_NEAR(cost, cost_star, 1e-6 * cost_star);
}

// Tangent-space direction of a world transform g applied to every kept block.
Eigen::VectorXd GaugeDirection(WindowSetup* s, const std::vector<double*>& blocks,
                               const std::vector<PriorBlockInfo>& infos, const Eigen::Vector3d& dt,
                               const Eigen::Vector3d& dphi) {
  constexpr double eps = 1e-6;
  int size = 0;
  for (const auto& b : infos) size += b.tangent;
  Eigen::VectorXd out(size);
  int off = 0;
  auto transformed = [&](double* blk, int ambient, double e) {
    std::vector<double> y(blk, blk + ambient);
    const Eigen::Quaterniond R(Eigen::AngleAxisd(e * dphi.norm(), dphi.normalized()));
    const Eigen::Vector3d t = e * dt;
    auto point = [&](double* v) {
      const Eigen::Vector3d p = R * Eigen::Vector3d(v[0], v[1], v[2]) + t;
      for (int k = 0; k < 3; ++k) v[k] = p[k];
    };
    auto dir = [&](double* v) {
      const Eigen::Vector3d p = R * Eigen::Vector3d(v[0], v[1], v[2]);
      for (int k = 0; k < 3; ++k) v[k] = p[k];
    };
    bool is_pose = false, is_knot = false;
    for (auto* kf : s->kfs) {
      is_pose = is_pose || blk == kf->pose;
      if (blk == kf->velocity) dir(y.data());
    }
    for (auto& [id, ks] : s->store.knots()) is_knot = is_knot || blk == ks->block;
    if (is_pose) {
      point(y.data());
      Eigen::Map<Eigen::Quaterniond> q(y.data() + 3);
      q = R * q;
    } else if (is_knot) {
      point(y.data());
      dir(y.data() + 3);
    }
    return y;
  };
  for (size_t i = 0; i < blocks.size(); ++i) {
    const PriorBlockInfo& b = infos[i];
    const std::vector<double> yp = transformed(blocks[i], b.ambient, eps);
    const std::vector<double> ym = transformed(blocks[i], b.ambient, -eps);
    Eigen::VectorXd dp(b.tangent), dm(b.tangent);
    if (b.manifold) {
      b.manifold->Minus(yp.data(), blocks[i], dp.data());
      b.manifold->Minus(ym.data(), blocks[i], dm.data());
    } else {
      for (int k = 0; k < b.ambient; ++k)
        dp[k] = yp[k] - blocks[i][k], dm[k] = ym[k] - blocks[i][k];
    }
    out.segment(off, b.tangent) = (dp - dm) / (2 * eps);
    off += b.tangent;
  }
  return out;
}

// Information the prior has along unit direction n, relative to its largest eigenvalue.
double RelativeInformation(const MarginalizationPriorFactor& prior, const Eigen::VectorXd& n) {
  const Eigen::MatrixXd H = prior.J().transpose() * prior.J();
  const double largest = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(H).eigenvalues().maxCoeff();
  const Eigen::VectorXd u = n.normalized();
  return u.dot(H * u) / largest;
}

TEST(Marginalizer, PriorAddsNoInformationAlongTheGauge) {
  for (bool gauge : {false, true}) {
    WindowSetup s;
    Build(&s);
    Marginalizer m;
    RegisterBlocks(&s, &m, false);
    AddKeyframeFactors(&s, 0, gauge, &m);
    std::unique_ptr<MarginalizationPriorFactor> prior;
    std::vector<double*> blocks;
    MarginalizationReport rep;
    ASSERT_TRUE(m.Compute(&prior, &blocks, &rep).ok());
    ASSERT_TRUE(prior);
    const auto& infos = prior->blocks();
    const Eigen::Vector3d z = Eigen::Vector3d::Zero();
    const double tx =
        RelativeInformation(*prior, GaugeDirection(&s, blocks, infos, Eigen::Vector3d::UnitX(), z));
    const double ty =
        RelativeInformation(*prior, GaugeDirection(&s, blocks, infos, Eigen::Vector3d::UnitY(), z));
    const double tz =
        RelativeInformation(*prior, GaugeDirection(&s, blocks, infos, Eigen::Vector3d::UnitZ(), z));
    const double yaw =
        RelativeInformation(*prior, GaugeDirection(&s, blocks, infos, z, Eigen::Vector3d::UnitZ()));
    const double roll =
        RelativeInformation(*prior, GaugeDirection(&s, blocks, infos, z, Eigen::Vector3d::UnitX()));
    std::printf(
        "%s gauge prior: rank %d of %d; information / largest along x %.1e, y %.1e, z %.1e, yaw "
        "%.1e; roll %.1e\n",
        gauge ? "with" : "without", rep.rank, rep.kept_dim, tx, ty, tz, yaw, roll);
    if (!gauge) {
      EXPECT_LT(rep.rank, rep.kept_dim);
      for (double v : {tx, ty, tz, yaw}) EXPECT_LT(v, 1e-9);
    } else {
      for (double v : {tx, ty, tz, yaw}) EXPECT_GT(v, 1e-6);  // the gauge prior is in it
    }
    EXPECT_GT(roll, 1e-6);  // gravity makes world roll observable
  }
}

}  // namespace
}  // namespace tunnelsam

#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include <string>

#include "core/geometry/manifolds.h"
#include "core/geometry/so3.h"
#include "datasets/analytic_spine.h"
#include "factors/cylinder_point_factor.h"
#include "factors/cylinder_segment_factor.h"
#include "factors/knot_bend_change_factor.h"
#include "factors/knot_chain_factor.h"
#include "factors/knot_manifold.h"
#include "factors/knot_slide_prior.h"
#include "factors/normal_tangent_factor.h"
#include "factors/wall_plane_factor.h"
#include "tests/test_util.h"

namespace tunnelsam {
namespace {

void KnotArray(const Knot& k, double* x) {
  for (int i = 0; i < 3; ++i) x[i] = k.r[i], x[3 + i] = k.t[i];
  x[6] = k.rho;
}
void PoseArray(const Pose& T, double* x) {
  for (int i = 0; i < 3; ++i) x[i] = T.p[i];
  x[3] = T.q.x(), x[4] = T.q.y(), x[5] = T.q.z(), x[6] = T.q.w();
}

double Eval(ceres::CostFunction* f, std::vector<double*> p, double* r_out = nullptr) {
  double r[8];
  EXPECT_TRUE(f->Evaluate(p.data(), r, nullptr));
  if (r_out) std::copy(r, r + f->num_residuals(), r_out);
  return r[0];
}

// The hand-written cylinder factor against its autodiff twin at `blocks` (pose, knot a,
// knot b; ambient): equal residuals and Jacobians. Returns the residual; J receives the
// hand-written Jacobians.
double ExpectCylinderMatchesAutodiff(const ceres::CostFunction& an, const ceres::CostFunction& ad,
                                     const double* const* blocks, double J[3][7],
                                     const std::string& where) {
  double ra = 0, rd = 0, Jd[3][7];
  double* pa[3] = {J[0], J[1], J[2]};
  double* pd[3] = {Jd[0], Jd[1], Jd[2]};
  EXPECT_TRUE(an.Evaluate(blocks, &ra, pa)) << where;
  EXPECT_TRUE(ad.Evaluate(blocks, &rd, pd)) << where;
  EXPECT_NEAR(ra, rd, 1e-12) << where;
  for (int b = 0; b < 3; ++b) {
    for (int k = 0; k < 7; ++k) {
      EXPECT_NEAR(J[b][k], Jd[b][k], 1e-9 * (1 + std::abs(Jd[b][k])))
          << where << " " << b << " " << k;
    }
  }
  return ra;
}

KnotChain Bend(double rho0, double rho1) {
  AnalyticSpine a(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX());
  a.AddStraight(2);
  a.AddArc(M_PI / 4, 5, Eigen::Vector3d(0, -0.6, 0.8));
  MapConfig cfg;
  cfg.chord = 0.5;  // the tests index knots of a 0.5 m chain
  KnotChain c(cfg);
  EXPECT_TRUE(a.ToKnotChain(
                   cfg, [&](double s) { return rho0 + (rho1 - rho0) * s / 6.0; }, &c)
                  .ok());
  return c;
}

// A 0.5 m straight segment along x from the origin, radius rho_a -> rho_b, and the identity
// pose, as parameter blocks.
void StraightSegment(double rho_a, double rho_b, double ka[7], double kb[7], double pose[7]) {
  KnotArray(Knot{Eigen::Vector3d(0, 0, 0), Eigen::Vector3d::UnitX(), rho_a}, ka);
  KnotArray(Knot{Eigen::Vector3d(0.5, 0, 0), Eigen::Vector3d::UnitX(), rho_b}, kb);
  PoseArray(Pose(), pose);
}

TEST(CylinderPointFactor, ValuesOnAStraightTube) {
  double ka[7], kb[7], pose[7];
  StraightSegment(1.5, 1.6, ka, kb, pose);
  // 1 cm outside the wall at x = 0.2 (u = 0.4, radius 1.54), sigma 2 cm.
  std::unique_ptr<ceres::CostFunction> f(
      CylinderPointFactor::Create(Eigen::Vector3d(0.2, 0, 1.55), Pose(), 0.02));
  EXPECT_NEAR(Eval(f.get(), {pose, ka, kb}), 0.01 / 0.02, 1e-12);
  // The same point seen from a lidar 10 cm up, on a robot moved by 0.3 m along y.
  const Pose T_B_L(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 0.1));
  const Pose T_W_B(Eigen::Quaterniond(Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitX())),
                   Eigen::Vector3d(0, 0.3, 0));
  PoseArray(T_W_B, pose);
  const Eigen::Vector3d p_L = (T_W_B * T_B_L).Inverse() * Eigen::Vector3d(0.2, 0, 1.55);
  std::unique_ptr<ceres::CostFunction> g(CylinderPointFactor::Create(p_L, T_B_L, 0.02));
  EXPECT_NEAR(Eval(g.get(), {pose, ka, kb}), 0.5, 1e-12);
}

// A point that lies beyond its segment's end (it slid past the knot during a solve, its
// association held) keeps its distance across the tube: the segment goes on along the end's
// tangent at the end's radius. The distance to the end point itself, sqrt(1.55^2 + 0.1^2) =
// 3.2 mm more here (5.32 sigma instead of 5), grows along the axis and was a false axial
// measurement (issue 6).
TEST(CylinderPointFactor, BeyondASegmentsEndTheResidualIsTheDistanceAcrossTheTube) {
  double ka[7], kb[7], pose[7];
  StraightSegment(1.5, 1.5, ka, kb, pose);
  for (const double x : {0.6, -0.1}) {  // 10 cm beyond b, 10 cm before a
    const Eigen::Vector3d w(x, 0.3, std::sqrt(1.55 * 1.55 - 0.09));  // 5 cm outside the wall
    std::unique_ptr<ceres::CostFunction> an(CylinderPointFactor::Create(w, Pose(), 0.01));
    std::unique_ptr<ceres::CostFunction> ad(CylinderPointResidual::CreateAutoDiff(w, Pose(), 0.01));
    const double* blocks[3] = {pose, ka, kb};
    double J[3][7];
    const double r = ExpectCylinderMatchesAutodiff(*an, *ad, blocks, J, "x " + std::to_string(x));
    EXPECT_NEAR(r, 0.05 / 0.01, 1e-9) << x;
    EXPECT_NEAR(J[0][0], 0, 1e-12) << x;  // no gradient along the axis (x)
    EXPECT_NEAR(Eigen::Vector3d(J[0][0], J[0][1], J[0][2]).norm(), 1 / 0.01, 1e-9) << x;
  }
}

TEST(CylinderPointFactor, MatchesTheMapAndIsContinuousAcrossKnots) {
  const KnotChain c = Bend(1.5, 1.8);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  double pose[7];
  PoseArray(Pose(), pose);
  int checked = 0;
  for (int i = 0; i < 300; ++i) {
    const double s = 0.3 + (c.length() - 0.6) * (0.5 + 0.5 * u(rng));
    const double ang = M_PI * u(rng), r = 1.2 + 0.8 * (0.5 + 0.5 * u(rng));
    const Eigen::Vector3d w = c.FromLocal(s, r * std::cos(ang), r * std::sin(ang));
    const SpinePoint sp = c.ClosestPoint(w);
    const int seg = std::min(static_cast<int>(std::floor(sp.u)), c.back_id() - 1);
    double ka[7], kb[7];
    KnotArray(c.knot(seg), ka);
    KnotArray(c.knot(seg + 1), kb);
    std::unique_ptr<ceres::CostFunction> f(CylinderPointFactor::Create(w, Pose(), 1.0));
    EXPECT_NEAR(Eval(f.get(), {pose, ka, kb}), sp.distance - sp.radius, 1e-9) << s;
    ++checked;
  }
  EXPECT_EQ(checked, 300);
  // A point whose closest spine point is knot 5: segments 4-5 and 5-6 agree.
  const Knot& k5 = c.knot(5);
  const Eigen::Matrix3d A = c.FrameA(5.0);
  const Eigen::Vector3d w = k5.r + 1.7 * A.col(1);
  double k4[7], k5a[7], k6[7];
  KnotArray(c.knot(4), k4);
  KnotArray(k5, k5a);
  KnotArray(c.knot(6), k6);
  std::unique_ptr<ceres::CostFunction> f(CylinderPointFactor::Create(w, Pose(), 1.0));
  EXPECT_NEAR(Eval(f.get(), {pose, k4, k5a}), Eval(f.get(), {pose, k5a, k6}), 1e-9);
  EXPECT_NEAR(Eval(f.get(), {pose, k4, k5a}), 1.7 - k5.rho, 1e-9);
}

// The hand-written Jacobians against the autodiff ones of the same residual, ambient
// (7-wide) blocks: bent segments with a radius slope, random poses and extrinsics, points
// inside, outside and beyond the segment's ends (u* clamped, du* = 0 there).
TEST(CylinderPointFactor, AnalyticJacobiansEqualAutodiff) {
  const KnotChain c = Bend(1.5, 1.9);
  std::mt19937_64 rng(21);
  std::normal_distribution<double> n(0, 1);
  std::uniform_real_distribution<double> uni(-0.6, 1.6);
  int clamped = 0, interior = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const int seg = 1 + trial % 10;
    double ka[7], kb[7], pose[7];
    KnotArray(c.knot(seg), ka);
    KnotArray(c.knot(seg + 1), kb);
    for (int k = 3; k < 6; ++k) ka[k] *= 1.3, kb[k] *= 0.8;  // tangents need not be unit
    kb[6] += 0.05 * n(rng);
    const Pose T(test::RandomQuaternion(rng),
                 c.Position(seg + 0.5) + 0.3 * Eigen::Vector3d(n(rng), n(rng), n(rng)));
    PoseArray(T, pose);
    const double f = uni(rng);
    (f <= 0 || f >= 1 ? clamped : interior)++;
    const Eigen::Vector3d w =
        c.Position(seg + std::clamp(f, 0.0, 1.0)) +
        (1.2 + 0.5 * std::abs(n(rng))) * c.FrameA(seg + 0.5).col(1 + trial % 2) +
        (f < 0   ? f
         : f > 1 ? f - 1
                 : 0.0) *
            0.5 * c.Tangent(seg + 0.5);
    const Pose T_B_L(so3::ExpQuat(Eigen::Vector3d(0.1, 0.2, -0.1)), Eigen::Vector3d(0.05, 0, 0.1));
    const Eigen::Vector3d p_L = (T * T_B_L).Inverse() * w;
    std::unique_ptr<ceres::CostFunction> an(CylinderPointFactor::Create(p_L, T_B_L, 0.03));
    std::unique_ptr<ceres::CostFunction> ad(
        CylinderPointResidual::CreateAutoDiff(p_L, T_B_L, 0.03));
    const double* blocks[3] = {pose, ka, kb};
    double Ja[3][7];
    const double ra =
        ExpectCylinderMatchesAutodiff(*an, *ad, blocks, Ja, "trial " + std::to_string(trial));
    // Residual alone and a partial Jacobian request agree with the full evaluation.
    double r0 = 0;
    ASSERT_TRUE(an->Evaluate(blocks, &r0, nullptr));
    EXPECT_NEAR(r0, ra, 1e-12);
    double Jk[7];
    double* only_knot[3] = {nullptr, nullptr, Jk};
    ASSERT_TRUE(an->Evaluate(blocks, &r0, only_knot));
    for (int k = 0; k < 7; ++k) EXPECT_EQ(Jk[k], Ja[2][k]);
  }
  EXPECT_GT(clamped, 30);
  EXPECT_GT(interior, 60);
}

// The segment's control points are memoised by the knot values (SegmentControlPoints): the
// same blocks changed in place (as Ceres does between iterations) and alternating segments
// must still give the autodiff result of the values at hand.
TEST(CylinderPointFactor, MemoisedSegmentsFollowTheKnotValues) {
  const KnotChain c = Bend(1.5, 1.9);
  double ka[7], kb[7], kc[7], pose[7];
  KnotArray(c.knot(3), ka);
  KnotArray(c.knot(4), kb);
  KnotArray(c.knot(5), kc);
  PoseArray(Pose(Eigen::Quaterniond::Identity(), c.Position(3.5)), pose);
  const Eigen::Vector3d p_L = 1.4 * c.FrameA(3.5).col(1) + 0.1 * c.Tangent(3.5);
  std::unique_ptr<ceres::CostFunction> an(CylinderPointFactor::Create(p_L, Pose(), 0.03));
  std::unique_ptr<ceres::CostFunction> ad(CylinderPointResidual::CreateAutoDiff(p_L, Pose(), 0.03));
  auto check = [&](const double* a, const double* b) {
    const double* blocks[3] = {pose, a, b};
    double J[3][7];
    return ExpectCylinderMatchesAutodiff(*an, *ad, blocks, J, "memo");
  };
  const double r0 = check(ka, kb);
  check(kb, kc);  // another segment in between
  ka[1] += 0.02;  // the same block moved in place
  ka[4] += 0.01;
  const double r1 = check(ka, kb);
  EXPECT_GT(std::abs(r1 - r0), 1e-3);
  ka[1] -= 0.02;
  ka[4] -= 0.01;
  EXPECT_EQ(check(ka, kb), r0);
}

// One CylinderSegmentFactor with the loss inside against one CylinderPointFactor block per
// point with Ceres' loss: the same cost, gradient and Gauss-Newton matrix (so the same
// steps), with and without a robust loss, with outliers the loss down-weights; and a solve
// of the pose from a perturbed start ends at the same values and cost (the pose with both
// knots is not determined by one segment's points: there the two runs drift apart in the
// null space at rounding level).
TEST(CylinderSegmentFactor, SameCostGradientAndStepsAsOneBlockPerPoint) {
  const KnotChain c = Bend(1.5, 1.9);
  const int seg = 3;
  const Pose T_B_L(so3::ExpQuat(Eigen::Vector3d(0.1, 0.2, -0.1)), Eigen::Vector3d(0.05, 0, 0.1));
  const Pose T(so3::ExpQuat(Eigen::Vector3d(0.02, -0.03, 0.3)), c.Position(seg + 0.4));
  std::mt19937_64 rng(5);
  std::normal_distribution<double> n(0, 1);
  std::vector<Eigen::Vector3d> pts;
  std::vector<double> sigmas;
  for (int i = 0; i < 40; ++i) {
    const double f = 0.05 + 0.9 * (i + 0.5) / 40;
    const double ang = 2 * M_PI * i / 7.3;
    const Eigen::Matrix3d A = c.FrameA(seg + f);
    // Every 8th point 20 cm inside the wall (an obstacle): the Cauchy loss down-weights it.
    const double rho = c.knot(seg).rho + 0.4 * f * (c.knot(seg + 1).rho - c.knot(seg).rho) +
                       (i % 8 == 0 ? -0.2 : 0.01 * n(rng));
    const Eigen::Vector3d w =
        c.Position(seg + f) + rho * (std::cos(ang) * A.col(1) + std::sin(ang) * A.col(2));
    pts.push_back((T * T_B_L).Inverse() * w);
    sigmas.push_back(0.01 + 0.002 * (i % 3));
  }
  for (const std::string loss : {"cauchy", "none"}) {
    auto make_loss = [&]() -> ceres::LossFunction* {
      return loss == "none" ? nullptr : new ceres::CauchyLoss(2.5);
    };
    double pose[2][7], ka[2][7], kb[2][7];
    ceres::Problem problems[2];
    for (int v = 0; v < 2; ++v) {
      PoseArray(Pose(so3::ExpQuat(Eigen::Vector3d(0.01, 0, -0.02)) * T.q,
                     T.p + Eigen::Vector3d(0.03, -0.02, 0.04)),
                pose[v]);
      KnotArray(c.knot(seg), ka[v]);
      KnotArray(c.knot(seg + 1), kb[v]);
      ka[v][1] += 0.01, kb[v][6] += 0.02;
      ceres::Problem& pr = problems[v];
      pr.AddParameterBlock(pose[v], 7, new PoseManifold);
      pr.AddParameterBlock(ka[v], 7, new KnotManifold);
      pr.AddParameterBlock(kb[v], 7, new KnotManifold);
    }
    auto* seg_f = new CylinderSegmentFactor(T_B_L, make_loss());
    for (size_t i = 0; i < pts.size(); ++i) {
      problems[0].AddResidualBlock(CylinderPointFactor::Create(pts[i], T_B_L, sigmas[i]),
                                   make_loss(), pose[0], ka[0], kb[0]);
      seg_f->AddPoint(pts[i], sigmas[i]);
    }
    EXPECT_EQ(seg_f->num_residuals(), static_cast<int>(pts.size()) + 1);
    problems[1].AddResidualBlock(seg_f, nullptr, pose[1], ka[1], kb[1]);
    double cost[2];
    std::vector<double> grad[2];
    Eigen::MatrixXd H[2];
    for (int v = 0; v < 2; ++v) {
      ceres::CRSMatrix J;
      ASSERT_TRUE(
          problems[v].Evaluate(ceres::Problem::EvaluateOptions(), &cost[v], nullptr, &grad[v], &J));
      Eigen::MatrixXd Jd = Eigen::MatrixXd::Zero(J.num_rows, J.num_cols);
      for (int r = 0; r < J.num_rows; ++r) {
        for (int k = J.rows[r]; k < J.rows[r + 1]; ++k) Jd(r, J.cols[k]) = J.values[k];
      }
      H[v] = Jd.transpose() * Jd;
    }
    SCOPED_TRACE(loss);
    EXPECT_NEAR(cost[1], cost[0], 1e-12 * cost[0]);
    ASSERT_EQ(grad[0].size(), grad[1].size());
    const double gmax =
        Eigen::Map<const Eigen::VectorXd>(grad[0].data(), grad[0].size()).lpNorm<Eigen::Infinity>();
    for (size_t k = 0; k < grad[0].size(); ++k) EXPECT_NEAR(grad[1][k], grad[0][k], 1e-10 * gmax);
    EXPECT_LT((H[1] - H[0]).norm(), 1e-10 * H[0].norm());
    if (loss == "cauchy") {  // the loss acted: without it the cost is larger
      double plain = 0;
      for (size_t i = 0; i < pts.size(); ++i) {
        std::unique_ptr<ceres::CostFunction> f(
            CylinderPointFactor::Create(pts[i], T_B_L, sigmas[i]));
        double r = 0;
        const double* x[3] = {pose[0], ka[0], kb[0]};
        ASSERT_TRUE(f->Evaluate(x, &r, nullptr));
        plain += 0.5 * r * r;
      }
      EXPECT_GT(plain, 2 * cost[0]);
    }
    double final_cost[2];
    for (int v = 0; v < 2; ++v) {
      problems[v].SetParameterBlockConstant(ka[v]);
      problems[v].SetParameterBlockConstant(kb[v]);
      ceres::Solver::Options so;
      so.max_num_iterations = 20;
      so.function_tolerance = so.gradient_tolerance = so.parameter_tolerance = 0;
      ceres::Solver::Summary sum;
      ceres::Solve(so, &problems[v], &sum);
      final_cost[v] = sum.final_cost;
      EXPECT_LT(sum.final_cost, 0.9 * sum.initial_cost);
    }
    EXPECT_NEAR(final_cost[1], final_cost[0], 1e-10 * final_cost[0]);
    for (int k = 0; k < 7; ++k) EXPECT_NEAR(pose[1][k], pose[0][k], 1e-9);
  }
}

TEST(TunnelFactors, JacobiansAgainstNumericDifferentiation) {
  const KnotChain c = Bend(1.5, 1.9);  // radius slope: du*/dparams matters
  std::mt19937_64 rng(8);
  std::normal_distribution<double> n(0, 1);
  PoseManifold pm;
  KnotManifold km;
  const std::vector<const ceres::Manifold*> m3 = {&pm, &km, &km}, m2 = {&pm, &km}, mk = {&km, &km};
  for (int trial = 0; trial < 10; ++trial) {
    const int seg = 2 + trial % 8;
    double ka[7], kb[7], pose[7];
    KnotArray(c.knot(seg), ka);
    KnotArray(c.knot(seg + 1), kb);
    const Pose T(test::RandomQuaternion(rng),
                 c.Position(seg + 0.5) + 0.3 * Eigen::Vector3d(n(rng), n(rng), n(rng)));
    PoseArray(T, pose);
    const Eigen::Vector3d w =
        c.Position(seg + 0.4) + 1.6 * c.FrameA(seg + 0.4).col(1) * (trial % 2 ? 1 : -1);
    const Pose T_B_L(so3::ExpQuat(Eigen::Vector3d(0.1, 0.2, -0.1)), Eigen::Vector3d(0.05, 0, 0.1));
    const Eigen::Vector3d p_L = (T * T_B_L).Inverse() * w;
    {
      std::unique_ptr<ceres::CostFunction> f(CylinderPointFactor::Create(p_L, T_B_L, 0.03));
      EXPECT_LT(test::TangentJacobianError(*f, {pose, ka, kb}, m3), 1e-6);
    }
    {
      std::unique_ptr<ceres::CostFunction> f(NormalTangentFactor::Create(
          Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized(), T_B_L, 0.05));
      EXPECT_LT(test::TangentJacobianError(*f, {pose, ka}, m2), 1e-6);
    }
    {
      std::unique_ptr<ceres::CostFunction> f(KnotChainFactor::Create(0.5, KnotChainSigmas()));
      kb[6] += 0.01 * n(rng);
      EXPECT_LT(test::TangentJacobianError(*f, {ka, kb}, mk), 1e-6);
    }
  }
}

TEST(TunnelFactors, NormalTangentAndKnotChainValues) {
  const Knot a{Eigen::Vector3d(0, 0, 0), Eigen::Vector3d::UnitX(), 1.5};
  double ka[7], pose[7];
  KnotArray(a, ka);
  PoseArray(Pose(), pose);
  std::unique_ptr<ceres::CostFunction> nt(
      NormalTangentFactor::Create(Eigen::Vector3d(std::sin(0.1), std::cos(0.1), 0), Pose(), 0.1));
  EXPECT_NEAR(Eval(nt.get(), {pose, ka}), std::sin(0.1) / 0.1, 1e-12);
  // Knots on a circular arc with exact chords: only the bending term is non-zero.
  AnalyticSpine arc(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX());
  arc.AddArc(M_PI / 3, 4, Eigen::Vector3d::UnitZ());
  MapConfig cfg;
  cfg.chord = 0.5;  // KnotChainFactor below is built for 0.5 m chords
  KnotChain c(cfg);
  ASSERT_TRUE(arc.ToKnotChain(
                     cfg, [](double) { return 1.5; }, &c)
                  .ok());
  double k0[7], k1[7], r[8];
  KnotArray(c.knot(0), k0);
  KnotArray(c.knot(1), k1);
  const KnotChainSigmas sig;
  std::unique_ptr<ceres::CostFunction> kc(KnotChainFactor::Create(0.5, sig));
  Eval(kc.get(), {k0, k1}, r);
  EXPECT_NEAR(r[0], 0, 1e-9);
  for (int i = 1; i < 4; ++i) EXPECT_NEAR(r[i], 0, 1e-9);
  const double angle = 2 * std::asin(0.5 / (2 * 4));  // chord 0.5 on radius 4
  EXPECT_NEAR(std::hypot(r[4], std::hypot(r[5], r[6])), std::sin(angle) / (0.5 * sig.curvature),
              1e-9);
  EXPECT_NEAR(r[7], 0, 1e-12);
}

}  // namespace
}  // namespace tunnelsam

#include "factors/watson_tangent_prior.h"
#include "frontends/lidar/watson.h"

namespace tunnelsam {
namespace {

TEST(WatsonTangentPrior, CostIsTheModeLogLikelihoodAndJacobiansMatch) {
  const Eigen::Vector3d mu = Eigen::Vector3d(1, 0.2, -0.1).normalized();
  std::mt19937_64 rng(12);
  KnotManifold km;
  for (double kappa : {-2.0, -40.0, -300.0, 15.0}) {
    std::unique_ptr<ceres::CostFunction> f(WatsonTangentPrior::Create(mu, kappa, 1.0));
    for (double ang : {0.0, 1e-4, 0.05, 0.3, 1.2, M_PI / 2}) {
      const Eigen::Vector3d axis = mu.unitOrthogonal();
      const Eigen::Vector3d t = Eigen::AngleAxisd(ang, axis) * mu;
      double k[7] = {0, 0, 0, t.x(), t.y(), t.z(), 1.5}, r[3];
      const double* p[1] = {k};
      ASSERT_TRUE(f->Evaluate(p, r, nullptr));
      const double cost = 0.5 * (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
      const double expected = -std::log(watson::ModeLikelihood(t, mu, kappa)) +
                              std::log(watson::ModeLikelihood(mu, mu, kappa));
      EXPECT_NEAR(cost, expected, 1e-6 * (1 + expected)) << kappa << " " << ang;
      if (ang > 0) {
        EXPECT_LT(test::TangentJacobianError(*f, {k}, {&km}), 1e-5) << kappa << " " << ang;
      }
    }
  }
}

}  // namespace
}  // namespace tunnelsam

#include "factors/gauge_prior_factor.h"

namespace tunnelsam {
namespace {

// The gauge prior constrains position and world yaw, is blind to world roll and pitch
// (a world-frame tilt leaves it at zero), and its Jacobian matches numeric differentiation.
TEST(GaugePriorFactor, PositionAndYawOnly) {
  std::mt19937_64 rng(4);
  const Pose T0(test::RandomQuaternion(rng), Eigen::Vector3d(1, -2, 3));
  std::unique_ptr<ceres::CostFunction> f(GaugePriorFactor::Create(T0, 0.01, 0.001));
  PoseManifold pm;
  auto eval = [&](const Pose& T) {
    double x[7] = {T.p.x(), T.p.y(), T.p.z(), T.q.x(), T.q.y(), T.q.z(), T.q.w()};
    const double* px[1] = {x};
    Eigen::Vector4d r;
    EXPECT_TRUE(f->Evaluate(px, r.data(), nullptr));
    return r;
  };
  EXPECT_LT(eval(T0).norm(), 1e-12);
  for (const Eigen::Vector3d axis : {Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY()}) {
    const Pose tilted(Eigen::Quaterniond(Eigen::AngleAxisd(0.2, axis)) * T0.q, T0.p);
    EXPECT_LT(eval(tilted).norm(), 1e-12);  // roll / pitch in W: no information
  }
  const Pose yawed(Eigen::Quaterniond(Eigen::AngleAxisd(0.002, Eigen::Vector3d::UnitZ())) * T0.q,
                   T0.p + Eigen::Vector3d(0.01, 0, 0));
  const Eigen::Vector4d r = eval(yawed);
  EXPECT_NEAR(r[0], 1.0, 1e-9);
  EXPECT_NEAR(r[3], 2.0, 1e-9);
  double x[7] = {1.1, -2, 3.2, 0, 0, 0, 1};
  Eigen::Map<Eigen::Vector4d>(x + 3) = test::RandomQuaternion(rng).coeffs();
  EXPECT_LT(test::TangentJacobianError(*f, {x}, {&pm}), 1e-6);
}

// The knot slide prior constrains only the position along the first tangent: moving the
// knot across it, turning its tangent or changing its radius costs nothing.
TEST(KnotSlidePrior, OnlyTheSlideAlongTheFirstTangent) {
  const Eigen::Vector3d r0(1, 2, 3), t0 = Eigen::Vector3d(1, 1, 0).normalized();
  KnotSlidePrior f(r0, 2.0 * t0, 0.25);  // the tangent need not be unit
  double k[7] = {r0.x(), r0.y(), r0.z(), t0.x(), t0.y(), t0.z(), 1.5};
  const double* blocks[1] = {k};
  double r = 1, J[7];
  double* jac[1] = {J};
  ASSERT_TRUE(f.Evaluate(blocks, &r, jac));
  EXPECT_NEAR(r, 0, 1e-15);
  const Eigen::Vector3d across = t0.cross(Eigen::Vector3d::UnitZ()).normalized();
  for (int i = 0; i < 3; ++i) k[i] = r0[i] + 0.3 * across[i] + 0.1 * t0[i] + 0.2 * (i == 2);
  k[3] = 0, k[4] = 0, k[5] = 1, k[6] = 2;
  ASSERT_TRUE(f.Evaluate(blocks, &r, jac));
  EXPECT_NEAR(r, 0.1 / 0.25, 1e-12);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(J[i], t0[i] / 0.25, 1e-12);
  for (int i = 3; i < 7; ++i) EXPECT_EQ(J[i], 0.0);
}

}  // namespace
}  // namespace tunnelsam

namespace tunnelsam {
namespace {

// The compressed scan is exact: at any pose and wall its squared residual differs from the sum
// of the squared point residuals (n . (T_W_B p_B) - d) / sigma_i by one constant (the points'
// scatter about their own plane), so both have the same minimum, gradient and curvature.
// 60 points on a bumpy, tilted patch 3 m ahead, sigmas 1-4 cm; poses and walls up to
// 0.2 rad and 0.3 m apart.
TEST(WallPlaneFactor, EqualsTheSumOfItsPointResiduals) {
  std::vector<Eigen::Vector3d> p_B;
  std::vector<double> sigma;
  for (int i = 0; i < 60; ++i) {
    const double u = -1.2 + 2.4 * ((i * 37) % 60) / 59.0, v = -0.9 + 1.8 * ((i * 11) % 60) / 59.0;
    p_B.push_back(Eigen::Vector3d(3 + 0.1 * u + 0.02 * std::sin(5 * i), u, v));
    sigma.push_back(0.01 + 0.03 * ((i * 7) % 10) / 9.0);
  }
  const WallScanStatistic st = WallScanStatistic::FromPoints(p_B, sigma);
  ASSERT_EQ(st.points, 60);
  std::unique_ptr<ceres::CostFunction> f(WallPlaneFactor::Create(st));
  ASSERT_EQ(f->num_residuals(), 3);
  auto points_cost = [&](const double* pose, const double* wall) {
    const Eigen::Vector3d p(pose[0], pose[1], pose[2]);
    const Eigen::Quaterniond q(pose[6], pose[3], pose[4], pose[5]);
    const Eigen::Vector3d n = Eigen::Vector3d(wall[0], wall[1], wall[2]).normalized();
    double c = 0;
    for (size_t i = 0; i < p_B.size(); ++i) {
      const double r = (n.dot(q * p_B[i] + p) - wall[3]) / sigma[i];
      c += r * r;
    }
    return c;
  };
  auto factor_cost = [&](double* pose, double* wall) {
    double r[3];
    Eval(f.get(), {pose, wall}, r);
    return r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
  };
  double offset = 0;
  for (int k = 0; k < 6; ++k) {
    double pose[7], wall[4];
    PoseArray(Pose(so3::ExpQuat(Eigen::Vector3d(0.03 * k, -0.2 + 0.05 * k, 0.1)),
                   Eigen::Vector3d(0.05 * k, 0.3 - 0.1 * k, 0.02)),
              pose);
    const Eigen::Vector3d n =
        so3::ExpQuat(Eigen::Vector3d(0, 0.04 * k - 0.1, 0.02 * k)) * -Eigen::Vector3d::UnitX();
    wall[0] = 2 * n.x(), wall[1] = 2 * n.y(), wall[2] = 2 * n.z();  // not unit: normalised
    wall[3] = -3.2 + 0.05 * k;
    const double d = points_cost(pose, wall) - factor_cost(pose, wall);
    if (k == 0) offset = d;
    EXPECT_GT(d, 0) << k;  // the scatter about the own plane
    EXPECT_NEAR(d, offset, 1e-8 * points_cost(pose, wall)) << k;
  }
  // Too few usable points: no statistic.
  EXPECT_EQ(WallScanStatistic::FromPoints({p_B[0], p_B[1], p_B[2]}, {0.01, 0, 0.01}).points, 0);
  EXPECT_EQ(
      WallScanStatistic::FromPoints({p_B[0], p_B[1], p_B[2]}, {0.01, std::nan(""), 0.01}).points,
      0);
}

// In a straight tube the cylinder points leave the axial position free (their cost is the same
// after an axial shift); the points of a known wall across it fix it; and from a fixed pose the
// wall's plane is estimated on its manifold from a rough start (5 deg, 10 cm).
TEST(WallPlaneFactor, FixesTheAxialPositionInAStraightTube) {
  const Knot a{Eigen::Vector3d(-2, 0, 0), Eigen::Vector3d::UnitX(), 1.5};  // long: no end
  const Knot b{Eigen::Vector3d(2, 0, 0), Eigen::Vector3d::UnitX(), 1.5};
  const Pose T_true(so3::ExpQuat(Eigen::Vector3d(0.02, -0.01, 0.1)), Eigen::Vector3d(0.25, 0, 0));
  const double wall_x = 2.5;
  std::vector<Eigen::Vector3d> cyl, flat;
  for (int i = 0; i < 40; ++i) {
    const double th = 2 * M_PI * i / 40, x = 0.05 + 0.4 * (i % 7) / 6.0;
    cyl.push_back(T_true.Inverse() * Eigen::Vector3d(x, 1.5 * std::cos(th), 1.5 * std::sin(th)));
    const double r = 0.3 + 0.5 * (i % 3);
    flat.push_back(T_true.Inverse() *
                   Eigen::Vector3d(wall_x, r * std::cos(th), 0.5 * r * std::sin(th)));
  }
  const double true_wall[4] = {-1, 0, 0, -wall_x};
  enum Case { kCylinderOnly, kKnownWall, kWallFromFixedPose };
  for (Case c : {kCylinderOnly, kKnownWall, kWallFromFixedPose}) {
    double ka[7], kb[7], pose[7], wall[4];
    KnotArray(a, ka);
    KnotArray(b, kb);
    PoseArray(c == kWallFromFixedPose ? T_true
                                      : Pose(T_true.q, T_true.p + Eigen::Vector3d(-0.3, 0.02, 0)),
              pose);
    std::copy(true_wall, true_wall + 4, wall);
    if (c == kWallFromFixedPose) {
      const Eigen::Vector3d n0 =
          so3::ExpQuat(Eigen::Vector3d(0, 0.09, 0)) * -Eigen::Vector3d::UnitX();
      wall[0] = n0.x(), wall[1] = n0.y(), wall[2] = n0.z(), wall[3] = -wall_x + 0.1;
    }
    ceres::Problem problem;
    problem.AddParameterBlock(pose, 7, new PoseManifold);
    for (double* k : {ka, kb}) {
      problem.AddParameterBlock(k, 7);
      problem.SetParameterBlockConstant(k);
    }
    for (const auto& p : cyl) {
      problem.AddResidualBlock(CylinderPointFactor::Create(p, Pose(), 0.01), nullptr, pose, ka, kb);
    }
    if (c != kCylinderOnly) {
      problem.AddParameterBlock(wall, 4, new WallManifold);
      problem.AddResidualBlock(WallPlaneFactor::Create(WallScanStatistic::FromPoints(
                                   flat, std::vector<double>(flat.size(), 0.01))),
                               nullptr, pose, wall);
      if (c == kKnownWall) problem.SetParameterBlockConstant(wall);
      if (c == kWallFromFixedPose) problem.SetParameterBlockConstant(pose);
    }
    ceres::Solver::Options so;
    so.max_num_iterations = 50;
    ceres::Solver::Summary sum;
    ceres::Solve(so, &problem, &sum);
    const Eigen::Vector3d p(pose[0], pose[1], pose[2]);
    const Eigen::Vector3d n(wall[0], wall[1], wall[2]);
    std::printf("case %d: axial error %.4f m, lateral %.4f m, wall %.4f deg %.4f m\n", c,
                p.x() - T_true.p.x(), p.y() - T_true.p.y(),
                std::acos(std::min(1.0, -n.x() / n.norm())) * 180 / M_PI, wall[3] + wall_x);
    EXPECT_LT(std::abs(p.y() - T_true.p.y()), 1e-3);  // the cylinder fixes the cross-section
    if (c == kCylinderOnly) {  // its cost does not change along the axis: nothing fixes it
      double cost0 = 0, cost1 = 0;
      problem.Evaluate(ceres::Problem::EvaluateOptions(), &cost0, nullptr, nullptr, nullptr);
      pose[0] += 0.3;
      problem.Evaluate(ceres::Problem::EvaluateOptions(), &cost1, nullptr, nullptr, nullptr);
      EXPECT_NEAR(cost0, cost1, 1e-9 * (1 + cost0));
    }
    if (c == kKnownWall) {
      EXPECT_NEAR(p.x(), T_true.p.x(), 1e-6);
    }
    if (c == kWallFromFixedPose) {
      EXPECT_NEAR(n.norm(), 1.0, 1e-12);  // stayed on the sphere
      EXPECT_NEAR(-n.x(), 1.0, 1e-10);
      EXPECT_NEAR(wall[3], -wall_x, 1e-6);
    }
  }
}

// The bend change is zero along a circular arc (whatever its radius) and along a straight
// line, and 2 kappa / sigma where the spine zig-zags with curvature +-kappa.
TEST(KnotBendChangeFactor, ZeroOnArcsLargeOnZigZags) {
  const double l = 0.5, sigma = 0.1;
  auto knot_on_arc = [&](double R, int i, double* x) {  // arc of radius R in the x-z plane
    const double a = i * l / R;
    const Knot k{Eigen::Vector3d(R * std::sin(a), 0, R * (1 - std::cos(a))),
                 Eigen::Vector3d(std::cos(a), 0, std::sin(a)), 1.5};
    KnotArray(k, x);
  };
  std::unique_ptr<ceres::CostFunction> f(KnotBendChangeFactor::Create(l, sigma));
  for (double R : {12.0, 30.0, 1e6}) {
    double a[7], b[7], c[7], r[3];
    knot_on_arc(R, 0, a);
    knot_on_arc(R, 1, b);
    knot_on_arc(R, 2, c);
    Eval(f.get(), {a, b, c}, r);
    EXPECT_LT(Eigen::Vector3d(r[0], r[1], r[2]).norm(), 1e-9) << R;
  }
  // Tangents alternating by +-theta about the x axis: curvature +kappa then -kappa.
  const double theta = 0.01, kappa = std::sin(2 * theta) / l;  // |t_a x t_b| / l
  double a[7], b[7], c[7], r[3];
  const Knot ka{Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(std::cos(theta), 0, -std::sin(theta)),
                1.5};
  const Knot kb{Eigen::Vector3d(l, 0, 0), Eigen::Vector3d(std::cos(theta), 0, std::sin(theta)),
                1.5};
  KnotArray(ka, a);
  KnotArray(kb, b);
  KnotArray(ka, c);
  c[0] = 2 * l;
  Eval(f.get(), {a, b, c}, r);
  EXPECT_NEAR(Eigen::Vector3d(r[0], r[1], r[2]).norm(), 2 * kappa / sigma, 1e-6);
}

}  // namespace
}  // namespace tunnelsam

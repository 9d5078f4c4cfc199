// The evaluation metrics against constructed errors: exact truth, rigid transforms (removed
// by the alignments), known cross-section / yaw offsets, a 1 % axial scale error, map errors,
// RPE of a pure yaw drift, bad input.
#include "apps/evaluation.h"

#include <gtest/gtest.h>

#include <algorithm>

#include "core/geometry/so3.h"
#include "datasets/scene.h"
#include "datasets/trajectory.h"

namespace tunnelsam::app {
namespace {

struct Fixture {
  Scene scene;
  std::vector<GroundTruthState> truth;
  std::vector<StampedPose> estimate;  // = truth at 10 Hz
};

Fixture Make() {
  Fixture f;
  SceneConfig sc;
  EXPECT_TRUE(SceneConfig::FromPreset("center-hill", &sc).ok());
  EXPECT_TRUE(Scene::Build(sc, 1, &f.scene).ok());
  std::unique_ptr<Trajectory> traj;
  FlightSummary sum;
  EXPECT_TRUE(PlanFlight(f.scene.spine(), 40, FlightConfig(), 1, &traj, &sum).ok());
  for (int i = 0; i <= 40 * 100; ++i) {
    GroundTruthState g;
    g.t_ns = int64_t(i) * 10000000;
    g.T_W_B = traj->At(i * 0.01).T_W_B;
    f.truth.push_back(g);
  }
  for (int i = 0; i < 400; ++i) {
    StampedPose p;
    p.t = 0.1 * i + 0.05;
    p.T_W_B = traj->At(p.t).T_W_B;
    f.estimate.push_back(p);
  }
  return f;
}

TEST(Evaluation, TruthHasNoErrorAndRigidMotionsAreAlignedAway) {
  const Fixture f = Make();
  EvaluationConfig cfg;
  TrajectoryEvaluation ev;
  ASSERT_TRUE(EvaluateTrajectory(f.estimate, f.truth, f.scene.spine(), cfg, &ev).ok());
  EXPECT_EQ(ev.matched, 400u);
  EXPECT_GT(ev.distance, 30);
  EXPECT_LT(ev.ate_se3.max, 1e-4);  // linear interpolation of the 100 Hz truth
  EXPECT_LT(ev.y.max, 1e-4);
  EXPECT_LT(ev.yaw_deg.max, 0.01);
  EXPECT_LT(ev.rpe[0].translation.max, 1e-4);
  // A yaw + translation of the whole estimate: 4-DoF and SE(3) alignment remove it.
  Pose T;
  T.q = Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()));
  T.p = Eigen::Vector3d(5, -2, 1);
  std::vector<StampedPose> moved = f.estimate;
  for (StampedPose& p : moved) p.T_W_B = T * p.T_W_B;
  ASSERT_TRUE(EvaluateTrajectory(moved, f.truth, f.scene.spine(), cfg, &ev).ok());
  EXPECT_LT(ev.ate_4dof.max, 1e-4);
  EXPECT_LT(ev.ate_se3.max, 1e-4);
  EXPECT_LT(ev.y.max, 1e-4);
  EXPECT_LT(ev.yaw_deg.max, 0.01);
  EXPECT_LT(ev.rpe[1].translation.max, 1e-4);  // RPE needs no alignment
  cfg.tunnel_alignment = Alignment::kNone;
  ASSERT_TRUE(EvaluateTrajectory(moved, f.truth, f.scene.spine(), cfg, &ev).ok());
  EXPECT_LT(ev.ate_4dof.max, 1e-4);    // the ATE is always aligned
  EXPECT_GT(ev.yaw_deg.median, 17.0);  // 0.3 rad
}

TEST(Evaluation, KnownTunnelFrameErrorsAreMeasured) {
  const Fixture f = Make();
  const KnotChain& map = f.scene.spine();
  // +2 cm along A_y, -1 cm along A_z, 0.5 deg about the local vertical, 1 % axial scale.
  std::vector<StampedPose> est = f.estimate;
  std::optional<double> hint;
  for (StampedPose& p : est) {
    ClosestPointQuery q;
    q.u_hint = hint;
    const SpinePoint sp = map.ClosestPoint(p.T_W_B.p, q);
    hint = sp.u;
    const Eigen::Matrix3d A = map.FrameA(sp.u);
    const Eigen::Matrix3d G = map.FrameG(sp.u);
    p.T_W_B.p += 0.02 * A.col(1) - 0.01 * A.col(2);
    p.T_W_B.q = Eigen::Quaterniond(Eigen::AngleAxisd(0.5 * M_PI / 180, G.col(2))) * p.T_W_B.q;
  }
  EvaluationConfig cfg;
  cfg.tunnel_alignment = Alignment::kNone;
  TrajectoryEvaluation ev;
  ASSERT_TRUE(EvaluateTrajectory(est, f.truth, map, cfg, &ev).ok());
  EXPECT_NEAR(ev.y.rmse, 0.02, 1e-4);
  EXPECT_NEAR(ev.z.rmse, 0.01, 1e-4);
  EXPECT_NEAR(ev.yaw_deg.median, 0.5, 0.01);
  EXPECT_LT(ev.roll_deg.max, 0.01);
  EXPECT_LT(ev.pitch_deg.max, 0.01);
  EXPECT_LT(ev.axial.max, 0.005);
  // Axial scale error: each estimate 1 % further along the spine from the first pose.
  std::vector<StampedPose> scaled = f.estimate;
  const double s0 = map.ClosestPoint(f.estimate.front().T_W_B.p).s;
  hint.reset();
  for (StampedPose& p : scaled) {
    ClosestPointQuery q;
    q.u_hint = hint;
    const LocalPosition lp = map.ToLocal(p.T_W_B.p, q);
    hint = map.ParameterAtArcLength(lp.s);
    p.T_W_B.p = map.FromLocal(s0 + 1.01 * (lp.s - s0), lp.y, lp.z);
  }
  ASSERT_TRUE(EvaluateTrajectory(scaled, f.truth, map, cfg, &ev).ok());
  double worst = 0;
  for (const PoseError& e : ev.errors) {
    worst = std::max(worst, std::abs(e.axial - 0.01 * (e.s_true - s0)));
  }
  std::printf("axial error vs 1 %% of (s - s0): worst deviation %.2e m; drift %.3f %% at worst\n",
              worst, ev.max_axial_drift_pct);
  EXPECT_LT(worst, 1e-3);
  EXPECT_GT(ev.max_axial_drift_pct, 0.9);  // flying away from the start: 1 % of distance
  EXPECT_LE(ev.max_axial_drift_pct, 1.0 + 1e-3);
  EXPECT_LT(ev.y.max, 0.002);
}

TEST(Evaluation, RpeOfAYawDriftAndMapErrors) {
  const Fixture f = Make();
  // Yaw drifting at 1 deg per metre travelled (a growing rotation about the world vertical,
  // applied on the left): a pair's relative rotation is off by exactly its distance in deg.
  std::vector<StampedPose> est = f.estimate;
  double dist = 0;
  for (size_t i = 0; i < est.size(); ++i) {
    if (i > 0) dist += (f.estimate[i].T_W_B.p - f.estimate[i - 1].T_W_B.p).norm();
    est[i].T_W_B.q =
        Eigen::Quaterniond(Eigen::AngleAxisd(dist * M_PI / 180, Eigen::Vector3d::UnitZ())) *
        est[i].T_W_B.q;
  }
  TrajectoryEvaluation ev;
  ASSERT_TRUE(EvaluateTrajectory(est, f.truth, f.scene.spine(), EvaluationConfig(), &ev).ok());
  ASSERT_EQ(ev.rpe.size(), 3u);
  // The expected error of each pair is its own travelled distance in degrees (pairs start
  // at every pose and end at the first pose at least one segment further).
  for (size_t k = 0; k < 3; ++k) {
    std::vector<double> expected;
    std::vector<double> d(est.size(), 0.0);
    for (size_t i = 1; i < est.size(); ++i) {
      d[i] = d[i - 1] + (f.estimate[i].T_W_B.p - f.estimate[i - 1].T_W_B.p).norm();
    }
    for (size_t i = 0, j = 1; i < est.size(); ++i) {
      j = std::max(j, i + 1);
      while (j < est.size() && d[j] - d[i] < ev.rpe[k].segment) ++j;
      if (j >= est.size()) break;
      expected.push_back(d[j] - d[i]);
    }
    std::sort(expected.begin(), expected.end());
    EXPECT_NEAR(ev.rpe[k].rotation_deg.median, expected[expected.size() / 2], 1e-6)
        << ev.rpe[k].segment << " m";
  }
  // Map: the true knots with 2 % larger radii and 1 cm offsets.
  std::vector<Knot> knots(f.scene.spine().knots().begin(), f.scene.spine().knots().end());
  for (Knot& k : knots) {
    k.rho *= 1.02;
    const Eigen::Vector3d side = k.t.cross(Eigen::Vector3d::UnitZ()).normalized();
    k.r += 0.01 * side;
  }
  const MapEvaluation me = EvaluateMap(knots, {}, Pose(), f.scene.spine());
  EXPECT_NEAR(me.radius_pct.median, 2.0, 0.01);
  EXPECT_NEAR(me.spine_distance.median, 0.01, 1e-4);
  EXPECT_LT(me.inclination_deg.max, 0.05);
  ASSERT_EQ(me.per_knot.size(), knots.size() - me.outside);
  for (const MapEvaluation::KnotError& k : me.per_knot) {
    EXPECT_NEAR(k.radius_pct, 2.0, 1e-6);
    EXPECT_NEAR(k.distance, 0.01, 1e-4);
  }
}

// A map that is right but placed 0.6 m along the spine from the truth (what axial drift does
// to a window's map): in the bend every knot's inclination is off by about the bend's
// curvature times the shift, but the profile's shape is not, and the shift is found.
TEST(Evaluation, InclinationProfileShapeApartFromAnAxialShift) {
  const Fixture f = Make();
  const KnotChain& truth = f.scene.spine();
  const double shift = 0.6;
  std::vector<Knot> knots;
  for (double s = 1.0; s < truth.ArcLength(truth.back_id()) - 1.0; s += 0.5) {
    const SpinePoint sp = truth.AtArcLength(s);
    const SpinePoint ahead = truth.AtArcLength(s + shift);
    Knot k;
    k.r = ahead.position;  // the truth's shape, each knot 0.6 m further along
    k.t = sp.tangent;
    k.rho = sp.radius;
    knots.push_back(k);
  }
  const MapEvaluation me = EvaluateMap(knots, {}, Pose(), truth);
  // center-hill: a 30 deg bend of radius 12 m, i.e. 0.6 m / 12 m = 2.9 deg inside it.
  EXPECT_GT(me.inclination_deg.max, 2.5);
  EXPECT_GT(me.inclination_deg.rmse, 0.5);
  EXPECT_NEAR(me.profile_shift_m, -shift, 0.02);
  EXPECT_LT(me.inclination_shape_deg.rmse, 0.05);
  EXPECT_GE(me.inclination_shape_deg.n * 10, knots.size() * 9);
  // Unshifted: no shift, the same figures both ways.
  std::vector<Knot> exact;
  for (double s = 1.0; s < truth.ArcLength(truth.back_id()) - 1.0; s += 0.5) {
    const SpinePoint sp = truth.AtArcLength(s);
    exact.push_back(Knot{sp.position, sp.tangent, sp.radius});
  }
  const MapEvaluation m0 = EvaluateMap(exact, {}, Pose(), truth);
  EXPECT_NEAR(m0.profile_shift_m, 0.0, 1e-9);
  EXPECT_LT(m0.inclination_deg.max, 0.01);
  EXPECT_LT(m0.inclination_shape_deg.max, 0.01);
  // The level section only (before the bend at 45 m), tangents tilted +-0.2 deg by turns:
  // every shift fits alike, so none is reported and the shape error is the plain one.
  std::vector<Knot> level;
  for (double s = 1.0; s < 40.0; s += 0.5) {
    const SpinePoint sp = truth.AtArcLength(s);
    const double tilt = (level.size() % 2 ? 0.2 : -0.2) * M_PI / 180;
    const Eigen::Vector3d side = sp.tangent.cross(Eigen::Vector3d::UnitZ()).normalized();
    level.push_back(Knot{sp.position, Eigen::AngleAxisd(tilt, side) * sp.tangent, sp.radius});
  }
  const MapEvaluation ml = EvaluateMap(level, {}, Pose(), truth);
  EXPECT_NEAR(ml.inclination_deg.rmse, 0.2, 0.01);
  EXPECT_NEAR(ml.profile_shift_m, 0.0, 1e-9);
  EXPECT_NEAR(ml.inclination_shape_deg.rmse, ml.inclination_deg.rmse, 1e-6);
}

TEST(Evaluation, BadInput) {
  const Fixture f = Make();
  TrajectoryEvaluation ev;
  std::vector<StampedPose> est = f.estimate;
  std::swap(est[10], est[11]);
  Status st = EvaluateTrajectory(est, f.truth, f.scene.spine(), EvaluationConfig(), &ev);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("not increasing"), std::string::npos);
  est = f.estimate;
  for (StampedPose& p : est) p.t += 1000;  // outside the truth
  st = EvaluateTrajectory(est, f.truth, f.scene.spine(), EvaluationConfig(), &ev);
  EXPECT_FALSE(st.ok());
  est = f.estimate;
  est[5].T_W_B.p.x() = NAN;  // skipped, counted
  ASSERT_TRUE(EvaluateTrajectory(est, f.truth, f.scene.spine(), EvaluationConfig(), &ev).ok());
  EXPECT_EQ(ev.unmatched, 1u);
  Alignment a;
  EXPECT_FALSE(ParseAlignment("sim3", &a).ok());
}

// The own-map (intrinsic) evaluation: the truth projected onto a rigidly moved and
// reversed copy of the true map has no error (alignment-free, s direction detected); a
// 2 % stretch of the travelled arc length shows as the axial error and its NEES against
// a reported sigma.
TEST(Evaluation, OwnMapIsAlignmentFreeAndChecksTheAxialSigma) {
  const Fixture f = Make();
  const KnotChain& truth_map = f.scene.spine();
  Pose T;
  T.q = Eigen::Quaterniond(Eigen::AngleAxisd(-0.7, Eigen::Vector3d::UnitZ()));
  T.p = Eigen::Vector3d(-3, 4, 0.5);
  KnotChain moved(truth_map.config());
  for (int id = truth_map.back_id(); id >= truth_map.front_id(); --id) {
    Knot k = truth_map.knot(id);
    k.r = T * k.r;
    k.t = -(T.q * k.t);
    ASSERT_TRUE(moved.PushBack(k).ok());
  }
  std::vector<StampedPose> est = f.estimate;
  for (StampedPose& p : est) p.T_W_B = T * p.T_W_B;
  std::vector<LocalEstimate> local = ProjectOntoMap(est, moved);
  ASSERT_GT(local.size(), 300u);
  IntrinsicEvaluation ev;
  ASSERT_TRUE(EvaluateIntrinsic(local, f.truth, truth_map, &ev).ok());
  EXPECT_TRUE(ev.reversed);
  EXPECT_LT(ev.y.max, 1e-3);
  EXPECT_LT(ev.z.max, 1e-3);
  EXPECT_LT(ev.axial.max, 2e-3);
  EXPECT_LT(ev.yaw_deg.max, 0.05);
  EXPECT_LT(ev.roll_deg.max, 0.05);
  EXPECT_LT(ev.pitch_deg.max, 0.05);
  EXPECT_EQ(ev.with_sigma, 0u);
  // Stretch the travelled arc length by 2 % and report sigma = 1 % of it (NEES ~ 4).
  const double s0 = local.front().s;
  for (LocalEstimate& l : local) {
    const double d = l.s - s0;
    l.s = s0 + 1.02 * d;
    l.sigma_axial = 0.01 * std::abs(d) + 1e-3;
  }
  ASSERT_TRUE(EvaluateIntrinsic(local, f.truth, truth_map, &ev).ok());
  double travelled = 0;
  for (const LocalEstimate& l : local) travelled = std::max(travelled, std::abs(l.s - s0));
  EXPECT_NEAR(ev.axial.max, 0.02 * travelled / 1.02, 0.01);
  EXPECT_GT(ev.axial_nees, 2.0);
  EXPECT_LT(ev.axial_nees, 4.5);
  EXPECT_GT(ev.within_3sigma, 0.99);
  EXPECT_LT(ev.y.max, 1e-3);
  // An estimate whose arc length runs back while the robot flies on (a restart that falls
  // behind, a robot hovering in place) is still in the right direction: the yaw tells.
  for (LocalEstimate& l : local) l.s = s0 - 0.5 * (l.s - s0);
  ASSERT_TRUE(EvaluateIntrinsic(local, f.truth, truth_map, &ev).ok());
  EXPECT_TRUE(ev.reversed);  // the map's own direction, as above
  EXPECT_LT(ev.y.max, 1e-3);
  EXPECT_LT(ev.yaw_deg.max, 0.05);
  EXPECT_GT(ev.axial.max, 0.5 * travelled);
}

// The world axial error against the reported sigma: a yaw + translation of the whole
// estimate and a tilt of every attitude are removed by the first-pose alignment (roll and
// pitch are gravity's, not aligned); positions moved along the true spine's tangent by a
// known amount show as exactly that error, and a sigma of half of it as NEES 4.
TEST(Evaluation, WorldAxialErrorFromTheFirstPoseAndItsNees) {
  const Fixture f = Make();
  const KnotChain& map = f.scene.spine();
  Pose T;
  T.q = Eigen::Quaterniond(Eigen::AngleAxisd(1.1, Eigen::Vector3d::UnitZ()));
  T.p = Eigen::Vector3d(2, -7, 0.3);
  const Eigen::Quaterniond tilt(Eigen::AngleAxisd(0.01, Eigen::Vector3d::UnitX()));
  std::vector<StampedPose> est = f.estimate;
  std::vector<LocalEstimate> local;
  for (size_t i = 0; i < est.size(); ++i) {
    const double e = 0.002 * i;  // 0 at the first pose, 0.8 m at the last
    const Eigen::Vector3d& p = est[i].T_W_B.p;
    const Eigen::Vector3d t = map.FrameA(map.ClosestPoint(p).u).col(0);
    est[i].T_W_B = T * Pose(est[i].T_W_B.q * tilt, p + e * t);
    LocalEstimate l;
    l.t_ns = std::llround(est[i].t * 1e9);
    if (i % 2 == 1) l.sigma_axial = e / 2;  // every other pose reports a sigma
    local.push_back(l);
  }
  AxialConsistency ac;
  ASSERT_TRUE(EvaluateAxialConsistency(est, local, f.truth, map, &ac).ok());
  ASSERT_EQ(ac.errors.size(), 400u);
  for (size_t i = 0; i < ac.errors.size(); ++i) EXPECT_NEAR(ac.errors[i], 0.002 * i, 2e-3);
  EXPECT_EQ(ac.with_sigma, 200u);
  EXPECT_NEAR(ac.nees, 4.0, 0.1);
  EXPECT_DOUBLE_EQ(ac.within_3sigma, 1.0);
  // The same positions without the axial offsets: no error.
  for (size_t i = 0; i < est.size(); ++i) est[i].T_W_B = T * f.estimate[i].T_W_B;
  ASSERT_TRUE(EvaluateAxialConsistency(est, local, f.truth, map, &ac).ok());
  EXPECT_LT(ac.error.max, 1e-4);
  EXPECT_LT(ac.nees, 1e-6);
}

}  // namespace
}  // namespace tunnelsam::app

#include "core/map/knot_chain.h"

#include <ceres/jet.h>
#include <gtest/gtest.h>

#include "core/geometry/so3.h"
#include "core/map/bezier_segment.h"
#include "datasets/analytic_spine.h"
#include "tests/test_util.h"

namespace tunnelsam {
namespace {

constexpr double kRho = 1.5;

KnotChain Build(
    const AnalyticSpine& spine, double chord = 0.5,
    std::function<double(double)> radius = [](double) { return kRho; }) {
  MapConfig c;
  c.chord = chord;
  KnotChain chain(c);
  const Status st = spine.ToKnotChain(c, radius, &chain);
  EXPECT_TRUE(st.ok()) << st.message();
  return chain;
}

AnalyticSpine Straight() {
  AnalyticSpine s(Eigen::Vector3d(1, -2, 0.5), Eigen::Vector3d(1, 0.3, 0.1));
  s.AddStraight(12.0);
  return s;
}
AnalyticSpine HorizontalBend() {
  AnalyticSpine s(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX());
  s.AddStraight(3.0);
  s.AddArc(M_PI / 2, 6.0, Eigen::Vector3d::UnitZ());
  s.AddStraight(3.0);
  return s;
}
// 0° -> 30° incline with a smooth (circular, tangent-continuous) transition.
AnalyticSpine Incline() {
  AnalyticSpine s(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX());
  s.AddStraight(6.0);
  s.AddArc(M_PI / 6, 10.0, -Eigen::Vector3d::UnitY());
  s.AddStraight(6.0);
  return s;
}

// Brute force: dense sampling of every segment, then golden-section refinement.
double BruteForceClosest(const KnotChain& c, const Eigen::Vector3d& q, double* u_best) {
  const int n = 4000 * static_cast<int>(c.size());
  double best = 1e300, ub = 0;
  const double span = c.back_id() - c.front_id();
  for (int i = 0; i <= n; ++i) {
    const double u = c.front_id() + span * i / n;
    const double d = (c.Position(u) - q).norm();
    if (d < best) best = d, ub = u;
  }
  double a = std::max<double>(c.front_id(), ub - span / n),
         b = std::min<double>(c.back_id(), ub + span / n);
  const double g = (std::sqrt(5.0) - 1) / 2;
  for (int it = 0; it < 200; ++it) {
    const double x1 = b - g * (b - a), x2 = a + g * (b - a);
    if ((c.Position(x1) - q).norm() < (c.Position(x2) - q).norm())
      b = x2;
    else
      a = x1;
  }
  *u_best = 0.5 * (a + b);
  return (c.Position(*u_best) - q).norm();
}

std::vector<Eigen::Vector3d> QueriesInside(const KnotChain& c, int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> us(c.s_front() + 0.3, c.s_back() - 0.3);
  std::uniform_real_distribution<double> ang(-M_PI, M_PI), rad(0, 1.4);
  std::vector<Eigen::Vector3d> q;
  for (int i = 0; i < n; ++i) {
    const double s = us(rng), a = ang(rng), r = rad(rng);
    q.push_back(c.FromLocal(s, r * std::cos(a), r * std::sin(a)));
  }
  return q;
}

void ExpectClosestMatchesBruteForce(const KnotChain& c, uint64_t seed) {
  for (const Eigen::Vector3d& q : QueriesInside(c, 40, seed)) {
    double ub;
    const double d_bf = BruteForceClosest(c, q, &ub);
    const SpinePoint p = c.ClosestPoint(q);
    EXPECT_LT(std::abs(p.distance - d_bf), 1e-9) << q.transpose();
    EXPECT_LT((p.position - c.Position(ub)).norm(), 1e-6) << q.transpose();
    EXPECT_FALSE(p.ambiguous);
  }
}

TEST(KnotChain, PrunedClosestPointEqualsFullSearchFarFromTheSpine) {
  const KnotChain c = Build(HorizontalBend());
  std::mt19937_64 rng(21);
  std::uniform_real_distribution<double> u(-12, 12);
  for (int i = 0; i < 60; ++i) {
    const Eigen::Vector3d q(u(rng), u(rng), 0.5 * u(rng));
    double ub;
    const double d_bf = BruteForceClosest(c, q, &ub);
    EXPECT_LT(std::abs(c.ClosestPoint(q).distance - d_bf), 1e-9) << q.transpose();
    double best = 1e300;
    for (const SpinePoint& p : c.ClosestCandidates(q)) best = std::min(best, p.distance);
    EXPECT_LT(std::abs(best - d_bf), 1e-9);
  }
}

TEST(KnotChain, StraightArcLengthAndKnots) {
  const KnotChain c = Build(Straight());
  ASSERT_EQ(c.size(), 25u);
  for (int id = c.front_id(); id <= c.back_id(); ++id) {
    EXPECT_LT((c.Position(id) - c.knot(id).r).norm(), 1e-14);
    EXPECT_NEAR(c.ArcLength(id), 0.5 * id, 1e-12);
    EXPECT_NEAR(c.Radius(id), kRho, 1e-15);
  }
  EXPECT_NEAR(c.length(), 12.0, 1e-12);
  for (double s = 0; s <= 12.0; s += 0.37) {
    EXPECT_NEAR(c.ArcLength(c.ParameterAtArcLength(s)), s, 1e-12);
  }
  EXPECT_NEAR(c.Curvature(3.3), 0, 1e-12);
}

TEST(KnotChain, StraightClosestPointAndRaysAgainstAnalyticCylinder) {
  const AnalyticSpine spine = Straight();
  const KnotChain c = Build(spine);
  ExpectClosestMatchesBruteForce(c, 1);
  const Eigen::Vector3d o = spine.Position(0), a = spine.Tangent(0);
  std::mt19937_64 rng(2);
  int hits = 0;
  for (const Eigen::Vector3d& q : QueriesInside(c, 200, 3)) {
    // Analytic projection onto the axis.
    const double s = (q - o).dot(a);
    const SpinePoint p = c.ClosestPoint(q);
    EXPECT_NEAR(p.s, s, 1e-9);
    EXPECT_NEAR(p.distance, (q - o - s * a).norm(), 1e-9);
    // Ray against the analytic cylinder |(x - o) x a| = rho.
    const Eigen::Vector3d d = test::RandomUnit(rng);
    const Eigen::Vector3d w = (q - o) - (q - o).dot(a) * a, dp = d - d.dot(a) * a;
    const double A = dp.squaredNorm(), B = 2 * w.dot(dp), C = w.squaredNorm() - kRho * kRho;
    const double lambda = (-B + std::sqrt(B * B - 4 * A * C)) / (2 * A);
    const double s_hit = (q + lambda * d - o).dot(a);
    const auto hit = c.IntersectRay(q, d, 100.0);
    if (s_hit < 0 || s_hit > c.length()) {
      EXPECT_FALSE(hit.has_value()) << "ray leaves through an open end";
      continue;
    }
    ASSERT_TRUE(hit.has_value()) << q.transpose() << " dir " << d.transpose();
    EXPECT_NEAR(hit->range, lambda, 1e-9);
    EXPECT_NEAR(hit->s, s_hit, 1e-8);
    // Inward normal of a straight cylinder is the radial direction towards the axis.
    const Eigen::Vector3d radial = (w + lambda * dp).normalized();
    EXPECT_LT((hit->normal + radial).norm(), 1e-8);
    ++hits;
  }
  EXPECT_GT(hits, 100);
  // Short max range: no hit.
  EXPECT_FALSE(c.IntersectRay(c.Position(5.0), Eigen::Vector3d(0, 0, 1), 0.5).has_value());
}

// Distance from q to the analytic circle (centre, axis, radius R) — an independent torus.
double CircleDistance(const Eigen::Vector3d& q, const Eigen::Vector3d& centre,
                      const Eigen::Vector3d& axis, double R) {
  const Eigen::Vector3d v = q - centre;
  const double h = v.dot(axis);
  return std::hypot((v - h * axis).norm() - R, h);
}

TEST(KnotChain, BendClosestPointRaysAndCurvature) {
  const AnalyticSpine spine = HorizontalBend();
  const KnotChain c = Build(spine);
  ExpectClosestMatchesBruteForce(c, 4);
  // The Bezier spine follows the analytic arc closely (cubic with tangent handles).
  Eigen::Vector3d centre, axis;
  double R;
  ASSERT_TRUE(spine.ArcAt(3.0 + 0.5 * 6.0 * M_PI / 2, &centre, &axis, &R));
  double max_dev = 0;
  for (int id = c.front_id(); id < c.back_id(); ++id) {
    const double s_knot = c.ArcLength(id);
    if (s_knot < 3.5 || s_knot > 3.0 + 6.0 * M_PI / 2 - 1.0) continue;  // pure-arc segments
    for (double f = 0; f <= 1.0; f += 0.05) {
      max_dev = std::max(max_dev, std::abs(CircleDistance(c.Position(id + f), centre, axis, R)));
    }
    EXPECT_NEAR(c.Curvature(id + 0.5), 1.0 / R, 1e-3 / R);
  }
  EXPECT_LT(max_dev, 1e-9);
  // Rays from inside the arc section against the analytic torus.
  std::mt19937_64 rng(5);
  int checked = 0;
  for (int i = 0; i < 200 && checked < 60; ++i) {
    const double s = 4.5 + 3.0 * (i % 20) / 20.0;
    const Eigen::Vector3d q = c.FromLocal(s, 0.3 * std::sin(i), 0.4 * std::cos(i));
    const Eigen::Vector3d d = test::RandomUnit(rng);
    const auto hit = c.IntersectRay(q, d, 3.0);
    if (!hit) continue;
    if (hit->s < 4.0 || hit->s > 3.0 + 6.0 * M_PI / 2 - 1.0) continue;  // stay on the arc
    EXPECT_NEAR(CircleDistance(hit->point, centre, axis, R), kRho, 1e-6);
    // Independent root: bisection on the torus along the same ray.
    double a = 0, b = hit->range + 0.05;
    for (int k = 0; k < 200; ++k) {
      const double m = 0.5 * (a + b);
      (CircleDistance(q + m * d, centre, axis, R) < kRho ? a : b) = m;
    }
    EXPECT_NEAR(hit->range, a, 1e-7);
    ++checked;
  }
  EXPECT_GE(checked, 30);
}

TEST(KnotChain, InclineFramesAndLocalCoordinates) {
  const AnalyticSpine spine = Incline();
  const KnotChain c = Build(spine);
  ExpectClosestMatchesBruteForce(c, 6);
  const Eigen::Vector3d up(0, 0, 1);
  // Frames orthonormal, right-handed; A_x along the tangent; y horizontal; G_z up.
  Eigen::Matrix3d prevA = Eigen::Matrix3d::Zero(), prevG = Eigen::Matrix3d::Zero();
  double max_jump = 0;
  for (double s = c.s_front(); s <= c.s_back(); s += 1e-3) {
    const double u = c.ParameterAtArcLength(s);
    const Eigen::Matrix3d A = c.FrameA(u), G = c.FrameG(u);
    EXPECT_LT((A.transpose() * A - Eigen::Matrix3d::Identity()).norm(), 1e-12);
    EXPECT_LT((G.transpose() * G - Eigen::Matrix3d::Identity()).norm(), 1e-12);
    EXPECT_NEAR(A.determinant(), 1, 1e-12);
    EXPECT_NEAR(G.determinant(), 1, 1e-12);
    EXPECT_LT((A.col(0) - c.Tangent(u)).norm(), 1e-12);
    EXPECT_NEAR(A.col(1).dot(up), 0, 1e-12);
    EXPECT_LT((G.col(2) - up).norm(), 1e-12);
    EXPECT_LT((G.col(1) - A.col(1)).norm(), 1e-15);  // rotation about the common y axis
    if (s > c.s_front()) {
      max_jump = std::max(
          {max_jump, (A - prevA).cwiseAbs().maxCoeff(), (G - prevG).cwiseAbs().maxCoeff()});
    }
    prevA = A;
    prevG = G;
  }
  // Curvature is at most 1/10 m^-1: frames turn by at most ~1e-4 rad per millimetre.
  EXPECT_LT(max_jump, 2e-4);
  // On the incline, A is G pitched up by 30°.
  const double u_top = c.ParameterAtArcLength(c.s_back() - 1.0);
  EXPECT_NEAR(c.FrameA(u_top).col(0).dot(c.FrameG(u_top).col(0)), std::cos(M_PI / 6), 1e-9);
  EXPECT_NEAR(c.FrameA(u_top).col(0).z(), std::sin(M_PI / 6), 1e-9);
  // World <-> (s, y, z) and attitude <-> (roll, pitch, yaw) round trips.
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> uni(-1, 1);
  for (int i = 0; i < 100; ++i) {
    const double s = 0.5 + (c.length() - 1.0) * (0.5 + 0.5 * uni(rng));
    const double y = uni(rng), z = uni(rng);
    const Eigen::Vector3d p = c.FromLocal(s, y, z);
    const LocalPosition l = c.ToLocal(p);
    EXPECT_NEAR(l.s, s, 1e-9);
    EXPECT_NEAR(l.y, y, 1e-9);
    EXPECT_NEAR(l.z, z, 1e-9);
    EXPECT_NEAR(l.axial_offset, 0, 1e-9);
    const Eigen::Vector3d rpy(0.5 * uni(rng), 0.5 * uni(rng), 2 * uni(rng));
    const Eigen::Matrix3d R = c.FromLocalAttitude(s, rpy);
    EXPECT_LT((c.LocalAttitude(s, R) - rpy).norm(), 1e-12);
  }
  // A level robot facing up the incline has zero roll/pitch/yaw in G.
  const double s_top = c.s_back() - 1.0;
  const Eigen::Matrix3d G = c.FrameG(c.ParameterAtArcLength(s_top));
  EXPECT_LT(c.LocalAttitude(s_top, G).norm(), 1e-12);
}

TEST(KnotChain, VerticalShaftFramesStayDefined) {
  AnalyticSpine spine(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ());
  spine.AddStraight(5.0);
  const KnotChain c = Build(spine);
  const Eigen::Matrix3d A = c.FrameA(3.0);
  EXPECT_TRUE(A.allFinite());
  EXPECT_LT((A.transpose() * A - Eigen::Matrix3d::Identity()).norm(), 1e-12);
}

TEST(KnotChain, AmbiguityAtArcCentreAndHint) {
  // Query at the centre of a circular arc: a whole range of closest points (thesis Fig. 7.3).
  AnalyticSpine spine(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX());
  spine.AddArc(M_PI / 2, 2.0, Eigen::Vector3d::UnitZ());
  MapConfig cfg;
  cfg.chord = 0.5;
  cfg.ambiguity_tolerance = 1e-6;
  KnotChain c(cfg);
  ASSERT_TRUE(spine
                  .ToKnotChain(
                      cfg, [](double) { return 0.5; }, &c)
                  .ok());
  const Eigen::Vector3d centre(0, 2, 0);
  const SpinePoint p = c.ClosestPoint(centre);
  EXPECT_TRUE(p.ambiguous);
  EXPECT_GT(p.num_candidates, 1);
  ClosestPointQuery q;
  q.u_hint = 1.0;
  const SpinePoint h = c.ClosestPoint(centre, q);
  EXPECT_FALSE(h.ambiguous);
  EXPECT_LT(std::abs(h.u - 1.0), 0.2);
}

TEST(KnotChain, OrderingRuleResolvesTwoArms) {
  // Two straight arms at 90° (thesis Fig. 7.3 right / 7.4): points on the bisector are
  // equally close to both arms; the order of the queries picks the right one.
  MapConfig cfg;
  cfg.chord = 0.5;
  cfg.ambiguity_tolerance = 1e-6;
  AnalyticSpine spine(Eigen::Vector3d(-4, 0, 0), Eigen::Vector3d::UnitX());
  spine.AddStraight(3.9);
  spine.AddArc(M_PI / 2, 0.1, Eigen::Vector3d::UnitZ());
  spine.AddStraight(3.9);
  cfg.chord = 0.2;
  KnotChain c(cfg);
  ASSERT_TRUE(spine
                  .ToKnotChain(
                      cfg, [](double) { return 0.3; }, &c)
                  .ok());
  const Eigen::Vector3d corner = spine.Position(3.9 + 0.05 * M_PI);
  // Inside the L on its bisector: 1.5 m from both arms (y = 0 and x = 0).
  const Eigen::Vector3d amb(-1.5, 1.5, 0);
  const SpinePoint p = c.ClosestPoint(amb);
  ASSERT_TRUE(p.ambiguous) << "num " << p.num_candidates;
  // Sequence along the first arm, then the ambiguous point, then one further along arm 1:
  // the order forces the ambiguous query onto arm 1 (before the corner).
  std::vector<Eigen::Vector3d> qs = {spine.Position(1.0) + Eigen::Vector3d(0, -0.1, 0), amb,
                                     spine.Position(3.5) + Eigen::Vector3d(0, -0.1, 0)};
  const auto out = c.ClosestPointsOrdered(qs);
  EXPECT_FALSE(out[1].ambiguous);
  EXPECT_LT(out[1].u, out[2].u);
  EXPECT_GT(out[1].u, out[0].u);
  // With bounds beyond the corner, the second arm is chosen instead.
  ClosestPointQuery q;
  q.u_min = c.ClosestPoint(corner).u;
  EXPECT_GT(c.ClosestPoint(amb, q).u, q.u_min.value());
}

TEST(KnotChain, GrowsAtBothEndsWithStableArcLength) {
  MapConfig cfg;
  cfg.chord = 0.5;
  KnotChain c(cfg);
  ASSERT_TRUE(c.PushBack({Eigen::Vector3d(0, 0, 0), Eigen::Vector3d::UnitX(), 1.0}).ok());
  ASSERT_TRUE(c.PushBack({Eigen::Vector3d(0.5, 0, 0), Eigen::Vector3d::UnitX(), 1.0}).ok());
  ASSERT_TRUE(c.PushBack({Eigen::Vector3d(1.0, 0, 0), Eigen::Vector3d::UnitX(), 1.2}).ok());
  const Eigen::Vector3d p_before = c.Position(1.5);
  const double s_before = c.ArcLength(1.5);
  ASSERT_TRUE(c.PushFront({Eigen::Vector3d(-0.5, 0, 0), Eigen::Vector3d::UnitX(), 1.0}).ok());
  EXPECT_EQ(c.front_id(), -1);
  EXPECT_EQ(c.back_id(), 2);
  EXPECT_LT((c.Position(1.5) - p_before).norm(), 1e-15);
  EXPECT_NEAR(c.ArcLength(1.5), s_before, 1e-15);
  EXPECT_NEAR(c.ArcLength(-1), -0.5, 1e-12);
  EXPECT_NEAR(c.Radius(1.5), 1.1, 1e-15);  // linear in the parameter
  // Bad knots are refused with a reason.
  EXPECT_FALSE(c.PushBack({Eigen::Vector3d(3.0, 0, 0), Eigen::Vector3d::UnitX(), 1.0}).ok());
  EXPECT_FALSE(c.PushBack({Eigen::Vector3d(1.5, 0, 0), -Eigen::Vector3d::UnitX(), 1.0}).ok());
  EXPECT_FALSE(c.PushBack({Eigen::Vector3d(1.5, 0, 0), Eigen::Vector3d(2, 0, 0), 1.0}).ok());
  EXPECT_FALSE(c.PushBack({Eigen::Vector3d(1.5, 0, 0), Eigen::Vector3d::UnitX(), -1.0}).ok());
  EXPECT_FALSE(
      c.PushBack({Eigen::Vector3d(std::nan(""), 0, 0), Eigen::Vector3d::UnitX(), 1.0}).ok());
  const Status st = c.PushBack({Eigen::Vector3d(0.9, 0, 0), Eigen::Vector3d::UnitX(), 1.0});
  EXPECT_NE(st.message().find("chord"), std::string::npos) << st.message();
  // SetKnot moves a knot and updates arc lengths.
  ASSERT_TRUE(c.SetKnot(2, {Eigen::Vector3d(1.1, 0, 0), Eigen::Vector3d::UnitX(), 1.2}).ok());
  EXPECT_NEAR(c.ArcLength(2), 1.1, 1e-12);
  EXPECT_FALSE(c.SetKnot(7, {}).ok());
}

// A run of knots slid along a straight tube (what a batch solve does with the slide its
// weak prior leaves free): knots 4, 5 by 0.1, 0.2 m, knots 6-9 by 0.3 m. Updated one by one,
// knot 6 is 0.2 m from the old knot 7, outside the 50 % chord tolerance, and is refused;
// the run as a whole is a valid chain and SetKnots takes it. An inconsistent set leaves
// the chain unchanged.
TEST(KnotChain, SetKnotsMovesARunThatSetKnotRefusesOneByOne) {
  MapConfig cfg;
  cfg.chord = 0.5;
  KnotChain c(cfg);
  for (int i = 0; i < 10; ++i) {
    ASSERT_TRUE(c.PushBack({Eigen::Vector3d(0.5 * i, 0, 0), Eigen::Vector3d::UnitX(), 1.0}).ok());
  }
  auto slide = [](int id) { return std::min(0.3, 0.1 * (id - 3)); };
  std::map<int, Knot> slid;
  for (int id = 4; id <= 9; ++id) {
    slid[id] = {Eigen::Vector3d(0.5 * id + slide(id), 0, 0), Eigen::Vector3d::UnitX(), 1.0};
  }
  {
    KnotChain one = c;
    EXPECT_TRUE(one.SetKnot(4, slid[4]).ok());
    EXPECT_TRUE(one.SetKnot(5, slid[5]).ok());
    EXPECT_FALSE(one.SetKnot(6, slid[6]).ok());
  }
  ASSERT_TRUE(c.SetKnots(slid).ok());
  for (int id = 4; id <= 9; ++id) EXPECT_EQ(c.knot(id).r.x(), 0.5 * id + slide(id));
  EXPECT_NEAR(c.ArcLength(9), 4.8, 1e-12);
  EXPECT_NEAR(c.Position(6.5).x(), 3.55, 1e-12);  // segments rebuilt from the new knots
  // Knot 6 slid back and knot 7 put behind it: the chord between them points backwards.
  const KnotChain before = c;
  std::map<int, Knot> bad = {{6, {Eigen::Vector3d(3.2, 0, 0), Eigen::Vector3d::UnitX(), 1.0}},
                             {7, {Eigen::Vector3d(3.0, 0, 0), Eigen::Vector3d::UnitX(), 1.0}}};
  const Status st = c.SetKnots(bad);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("knots 6, 7"), std::string::npos) << st.message();
  for (int id = 0; id <= 9; ++id) EXPECT_EQ(c.knot(id).r, before.knot(id).r) << id;
  EXPECT_EQ(c.ArcLength(9), before.ArcLength(9));
  EXPECT_FALSE(c.SetKnots({{12, slid[4]}}).ok());  // no such knot
  EXPECT_TRUE(c.SetKnots({}).ok());
}

TEST(KnotChain, KnotMetricAndClosestToKnot) {
  const Knot a{Eigen::Vector3d(0, 0, 0), Eigen::Vector3d::UnitX(), 1};
  const Knot b{Eigen::Vector3d(3, 4, 0), Eigen::Vector3d(0, 1, 0), 1};
  EXPECT_NEAR(KnotChain::KnotDistance(a, b, 2.0, 3.0), 2.0 * 5 + 3.0 * 1, 1e-15);
  const Knot flipped{Eigen::Vector3d(0, 0, 0), -Eigen::Vector3d::UnitX(), 1};
  EXPECT_NEAR(KnotChain::KnotDistance(a, flipped, 1, 1), 0, 1e-15);  // axis, not direction
  const KnotChain c = Build(Straight());
  const Eigen::Vector3d o = Straight().Position(0), t = Straight().Tangent(0);
  Knot k{o + 4.2 * t + Eigen::Vector3d(0, 0, 0.3), t, 1};
  const SpinePoint p = c.ClosestToKnot(k);
  EXPECT_NEAR(p.s, 4.2 + 0.3 * t.z(), 1e-6);
}

TEST(KnotChain, MeshVerticesLieOnTheWall) {
  const KnotChain c = Build(Incline(), 0.5, [](double s) { return 1.5 + 0.02 * s; });
  const TriangleMesh m = c.Mesh(0.25, 24);
  ASSERT_FALSE(m.vertices.empty());
  EXPECT_EQ(m.vertices.size() % 24, 0u);
  EXPECT_EQ(m.faces.size(), 2 * 24 * (m.vertices.size() / 24 - 1));
  for (size_t i = 0; i < m.vertices.size(); i += 7) {
    const SpinePoint p = c.ClosestPoint(m.vertices[i].cast<double>());
    EXPECT_NEAR(p.distance, p.radius, 2e-3);  // float storage and the radius slope
  }
}

}  // namespace
}  // namespace tunnelsam

namespace tunnelsam {
namespace {

// The templated segment (what factors will differentiate) agrees with the map and its
// derivatives with respect to the knots are those of central differences.
TEST(BezierSegment, JetMatchesMapAndNumericDerivatives) {
  MapConfig cfg;
  KnotChain c(cfg);
  const Knot a{Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 0.1, 0).normalized(), 1.5};
  const Knot b{Eigen::Vector3d(0.5, 0.03, 0.02), Eigen::Vector3d(1, 0.2, 0.1).normalized(), 1.6};
  ASSERT_TRUE(c.PushBack(a).ok());
  ASSERT_TRUE(c.PushBack(b).ok());
  Eigen::Vector3d P[4];
  BezierControlPoints<double>(a.r, a.t, b.r, b.t, P);
  for (double f : {0.0, 0.3, 0.77, 1.0}) {
    EXPECT_LT((BezierPoint(P, f) - c.Position(f)).norm(), 1e-15);
    EXPECT_LT((BezierDerivative(P, f) - c.Derivative(f)).norm(), 1e-14);
  }
  using Jet = ceres::Jet<double, 3>;
  Eigen::Matrix<Jet, 3, 1> ra, ta, rb, tb, PJ[4];
  for (int i = 0; i < 3; ++i) {
    ra[i] = Jet(a.r[i], i);
    ta[i] = Jet(a.t[i]);
    rb[i] = Jet(b.r[i]);
    tb[i] = Jet(b.t[i]);
  }
  BezierControlPoints<Jet>(ra, ta, rb, tb, PJ);
  const Eigen::Matrix<Jet, 3, 1> pj = BezierPoint(PJ, 0.4);
  auto f = [&](const Eigen::VectorXd& r) -> Eigen::VectorXd {
    Eigen::Vector3d Q[4];
    BezierControlPoints<double>(Eigen::Vector3d(r), a.t, b.r, b.t, Q);
    return BezierPoint(Q, 0.4);
  };
  const Eigen::MatrixXd Jn = test::NumericJacobian(f, a.r, 1e-6);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) EXPECT_NEAR(pj[i].v[j], Jn(i, j), 1e-8);
  }
}

}  // namespace
}  // namespace tunnelsam

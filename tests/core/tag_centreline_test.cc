// The centreline from tag normals (thesis §8.3) against the simulator's true spine.
#include "core/map/tag_centreline.h"

#include <gtest/gtest.h>

#include <random>

#include "core/geometry/so3.h"
#include "datasets/scene.h"

namespace tunnelsam {
namespace {

TEST(TagCentreline, IntersectLinesAndBernstein) {
  // Two lines through (1, 2, 3): along x and along y + z.
  const Eigen::Vector3d x0(1, 2, 3);
  Eigen::Vector3d p;
  double rms = -1;
  ASSERT_TRUE(IntersectLines({x0 + Eigen::Vector3d(5, 0, 0), x0 - Eigen::Vector3d(0, 2, 2)},
                             {Eigen::Vector3d::UnitX(), Eigen::Vector3d(0, 1, 1)}, &p, &rms));
  EXPECT_LT((p - x0).norm(), 1e-12);
  EXPECT_LT(rms, 1e-12);
  // Skew lines: the midpoint of the common perpendicular, each 0.5 away.
  ASSERT_TRUE(IntersectLines({Eigen::Vector3d(0, 0, 0.5), Eigen::Vector3d(0, 0, -0.5)},
                             {Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY()}, &p, &rms));
  EXPECT_LT(p.norm(), 1e-12);
  EXPECT_NEAR(rms, 0.5, 1e-12);
  // Parallel lines have no intersection.
  EXPECT_FALSE(IntersectLines({Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitY()},
                              {Eigen::Vector3d::UnitX(), -Eigen::Vector3d::UnitX()}, &p));
  // Degree 1 is the straight segment; degree 2 its textbook form; derivatives.
  const std::vector<Eigen::Vector3d> c1 = {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(2, 4, 6)};
  EXPECT_LT((BernsteinPoint(c1, 0.25) - Eigen::Vector3d(0.5, 1, 1.5)).norm(), 1e-12);
  EXPECT_LT((BernsteinDerivative(c1, 0.7) - Eigen::Vector3d(2, 4, 6)).norm(), 1e-12);
  const std::vector<Eigen::Vector3d> c2 = {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 2, 0),
                                           Eigen::Vector3d(2, 0, 0)};
  const double t = 0.3;
  const Eigen::Vector3d b2 = (1 - t) * (1 - t) * c2[0] + 2 * t * (1 - t) * c2[1] + t * t * c2[2];
  EXPECT_LT((BernsteinPoint(c2, t) - b2).norm(), 1e-12);
  const Eigen::Vector3d d2 = 2 * (1 - t) * (c2[1] - c2[0]) + 2 * t * (c2[2] - c2[1]);
  EXPECT_LT((BernsteinDerivative(c2, t) - d2).norm(), 1e-12);
}

struct Fixture {
  Scene scene;
  std::map<int, Pose> tags;  // the level lines only (ids below `line_tags`)
};

std::unique_ptr<Fixture> MakeScene(bool mirror) {
  auto f = std::make_unique<Fixture>();
  SceneConfig sc;
  EXPECT_TRUE(SceneConfig::FromPreset("center-hill", &sc).ok());
  sc.tag_line_theta_deg = 30;
  sc.tag_line_mirror = mirror;
  sc.random_tags = 0;
  EXPECT_TRUE(Scene::Build(sc, 1, &f->scene).ok());
  for (const SceneTag& t : f->scene.tags()) f->tags[t.id] = t.T_W_tag;
  return f;
}

TEST(TagCentreline, TrueTagsGiveTheTrueSpine) {
  auto f = MakeScene(true);
  ASSERT_GE(f->tags.size(), 30u);
  TagCentreline cl;
  ASSERT_TRUE(FitTagCentreline(f->tags, TagCentrelineConfig(), &cl).ok());
  const KnotChain& truth = f->scene.spine();
  // One point per tag pair (each line tag pairs with its mirror image).
  EXPECT_EQ(cl.control_points.size(), f->tags.size() / 2);
  for (const Eigen::Vector3d& p : cl.control_points) {
    EXPECT_LT(truth.ClosestPoint(p).distance, 1e-6);
  }
  // The line spans (tags per side - 1) m at 1 m spacing; the end points, averaged over the
  // axial window, move inwards by up to half of it each.
  const double span = f->tags.size() / 2 - 1.0;
  EXPECT_LE(cl.chain.length(), span + 0.01);
  EXPECT_GE(cl.chain.length(), span - TagCentrelineConfig().axial_window - 0.01);
  double worst = 0;
  for (int id = cl.chain.front_id(); id <= cl.chain.back_id(); ++id) {
    const Knot& k = cl.chain.knot(id);
    const SpinePoint sp = truth.ClosestPoint(k.r);
    worst = std::max(worst, sp.distance);
    EXPECT_GT(k.t.dot(sp.tangent) * (k.t.dot(sp.tangent) > 0 ? 1 : -1), 1 - 1e-9);
    // The tags stand off the wall by the sagitta of their half-diagonal plus 2 mm.
    EXPECT_NEAR(k.rho, sp.radius, 0.01);
  }
  EXPECT_LT(worst, 1e-6);
  for (const auto& tr : cl.tag_radii) EXPECT_NEAR(tr.radius, cl.RadiusAt(tr.s), 1e-6);
}

TEST(TagCentreline, NoisyTagNormals) {
  // Tag orientations off by 0.5 deg (about what a tag map from a flight has), positions 3 mm.
  auto f = MakeScene(true);
  std::mt19937 rng(7);
  std::normal_distribution<double> n01;
  for (auto& [id, T] : f->tags) {
    const Eigen::Vector3d w(n01(rng), n01(rng), n01(rng));
    T.q = T.q * so3::ExpQuat(Eigen::Vector3d(0.5 * M_PI / 180 * w));
    T.p += 0.003 * Eigen::Vector3d(n01(rng), n01(rng), n01(rng));
  }
  auto fit = [&](double window, double* rms, double* worst) {
    TagCentrelineConfig c;
    c.axial_window = window;
    TagCentreline cl;
    ASSERT_TRUE(FitTagCentreline(f->tags, c, &cl).ok());
    double sq = 0;
    int n = 0;
    *worst = 0;
    for (int id = cl.chain.front_id(); id <= cl.chain.back_id(); ++id) {
      const double d = f->scene.spine().ClosestPoint(cl.chain.knot(id).r).distance;
      sq += d * d, *worst = std::max(*worst, d), ++n;
    }
    *rms = std::sqrt(sq / n);
  };
  double rms_pairs, max_pairs, rms, worst;
  fit(0.0, &rms_pairs, &max_pairs);
  fit(TagCentrelineConfig().axial_window, &rms, &worst);
  std::printf(
      "noisy tags: centreline from pairs RMS %.1f mm, max %.1f mm; with the axial window RMS "
      "%.1f mm, max %.1f mm from the true spine\n",
      1e3 * rms_pairs, 1e3 * max_pairs, 1e3 * rms, 1e3 * worst);
  // One pair's point moves by ~ r * 0.5 deg * sqrt(2) / sin(120 deg) ~ 2 cm; the window
  // averages 6 tags (~ 1 cm) and the Bezier curve neighbouring points; the ends (the curve
  // passes through the end points) are the worst.
  EXPECT_LT(rms, 0.015);
  EXPECT_LT(worst, 0.05);
  EXPECT_LT(rms, rms_pairs);
}

TEST(TagCentreline, ErrorsAndBadInput) {
  auto one_side = MakeScene(false);
  TagCentreline cl;
  const Status st = FitTagCentreline(one_side->tags, TagCentrelineConfig(), &cl);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("opposite tag pairs"), std::string::npos) << st.message();
  // NaN poses are skipped, not used.
  auto f = MakeScene(true);
  f->tags[999] = Pose(Eigen::Quaterniond::Identity(), Eigen::Vector3d::Constant(NAN));
  EXPECT_TRUE(FitTagCentreline(f->tags, TagCentrelineConfig(), &cl).ok());
  TagCentrelineConfig bad;
  bad.knot_spacing = 0;
  EXPECT_FALSE(FitTagCentreline(f->tags, bad, &cl).ok());
  EXPECT_FALSE(FitTagCentreline({}, TagCentrelineConfig(), &cl).ok());
}

}  // namespace
}  // namespace tunnelsam

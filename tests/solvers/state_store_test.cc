// The state store keeps block addresses stable under insertion and removal (a Ceres problem
// holds raw pointers), round-trips poses, velocities, biases and knots, and rejects
// duplicates and invalid knots; the factor-family config builds the configured losses.
#include "solvers/state_store.h"

#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include <cmath>

#include "solvers/factor_config.h"
#include "tests/test_util.h"

namespace tunnelsam {
namespace {

Eigen::Quaterniond SeededQuaternion(int i) {
  std::mt19937_64 rng(static_cast<uint64_t>(i) + 1);
  return test::RandomQuaternion(rng);
}

TEST(StateStore, AddressesStayPutAndValuesRoundTrip) {
  StateStore store;
  std::vector<KeyframeState*> ptrs;
  for (int i = 0; i < 200; ++i) {
    KeyframeState* kf = nullptr;
    ASSERT_TRUE(store.AddKeyframe(int64_t(i) * 100000000, &kf).ok());
    Pose T(SeededQuaternion(i), Eigen::Vector3d(i, -i, 0.5 * i));
    kf->SetPose(T);
    kf->SetVelocity(Eigen::Vector3d(1, 2, 3) * i);
    ImuBias b;
    b.acc = Eigen::Vector3d(0.1, 0.2, 0.3) * i;
    b.gyro = Eigen::Vector3d(0.01, 0.02, 0.03) * i;
    kf->SetBias(b);
    ptrs.push_back(kf);
  }
  for (int i = 0; i < 200; i += 2) ASSERT_TRUE(store.RemoveKeyframe(int64_t(i) * 100000000));
  for (int i = 0; i < 300; ++i) {  // more growth after removals
    KeyframeState* kf = nullptr;
    ASSERT_TRUE(store.AddKeyframe(int64_t(100000 + i) * 100000000, &kf).ok());
  }
  for (int i = 1; i < 200; i += 2) {
    KeyframeState* kf = store.keyframe(int64_t(i) * 100000000);
    ASSERT_EQ(kf, ptrs[i]);  // the same block
    const Pose T = kf->T_W_B();
    EXPECT_LT((T.p - Eigen::Vector3d(i, -i, 0.5 * i)).norm(), 1e-12);
    EXPECT_LT(T.q.angularDistance(SeededQuaternion(i)), 1e-12);
    EXPECT_LT((kf->v_W() - Eigen::Vector3d(1, 2, 3) * i).norm(), 1e-12);
    EXPECT_LT((kf->Bias().gyro - Eigen::Vector3d(0.01, 0.02, 0.03) * i).norm(), 1e-12);
  }
  EXPECT_EQ(store.keyframe(0), nullptr);
  EXPECT_FALSE(store.AddKeyframe(100000000, nullptr).ok());  // exists
  EXPECT_EQ(store.keyframes().size(), 400u);
  int64_t last = -1;
  for (const auto& [t, kf] : store.keyframes()) {  // time order
    EXPECT_GT(t, last);
    last = t;
  }
  Knot k;
  k.r = Eigen::Vector3d(1, 2, 3);
  k.t = Eigen::Vector3d(0, 2, 0);  // normalised on the way in
  k.rho = 1.5;
  KnotState* ks = nullptr;
  ASSERT_TRUE(store.AddKnot(-3, k, &ks).ok());
  EXPECT_EQ(store.knot(-3), ks);
  EXPECT_LT((ks->ToKnot().t - Eigen::Vector3d::UnitY()).norm(), 1e-15);
  EXPECT_FALSE(store.AddKnot(-3, k, nullptr).ok());
  k.rho = 0;
  EXPECT_FALSE(store.AddKnot(4, k, nullptr).ok());
  k.rho = 1;
  k.r.x() = NAN;
  EXPECT_FALSE(store.AddKnot(5, k, nullptr).ok());
  EXPECT_TRUE(store.RemoveKnot(-3));
  EXPECT_FALSE(store.RemoveKnot(-3));
}

TEST(StateStore, TagLandmarks) {
  StateStore store;
  TagState* t = nullptr;
  const Pose T(Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY())),
               Eigen::Vector3d(1, 2, 3));
  ASSERT_TRUE(store.AddTag(7, 0.165, T, &t).ok());
  ASSERT_EQ(store.tag(7), t);
  EXPECT_NEAR((t->T_W_tag().p - T.p).norm(), 0, 1e-12);
  EXPECT_NEAR(t->T_W_tag().q.angularDistance(T.q), 0, 1e-12);
  EXPECT_FALSE(store.AddTag(7, 0.165, T, nullptr).ok());  // exists
  Pose bad = T;
  bad.p.x() = std::nan("");
  EXPECT_FALSE(store.AddTag(8, 0.165, bad, nullptr).ok());
  EXPECT_FALSE(store.AddTag(9, 0.0, T, nullptr).ok());
  EXPECT_EQ(store.tag(8), nullptr);
  EXPECT_EQ(store.tags().size(), 1u);
}

// rho(s) of each configured loss against Ceres' own, and the weight as a ScaledLoss.
TEST(FactorConfig, LossesAndWeights) {
  FactorFamilyConfig c;
  EXPECT_EQ(c.MakeLoss(), nullptr);  // plain least squares
  std::string why;
  for (const char* name : {"huber", "cauchy", "soft_l1", "arctan", "tukey"}) {
    c.loss = name;
    c.loss_scale = 2.0;
    c.weight = 3.0;
    ASSERT_TRUE(c.IsValid("cylinder", &why)) << why;
    std::unique_ptr<ceres::LossFunction> l(c.MakeLoss());
    ASSERT_NE(l, nullptr);
    double rho[3], ref[3];
    l->Evaluate(9.0, rho);  // residual 3 sigma
    std::unique_ptr<ceres::LossFunction> base;
    if (std::string(name) == "huber") base.reset(new ceres::HuberLoss(2.0));
    if (std::string(name) == "cauchy") base.reset(new ceres::CauchyLoss(2.0));
    if (std::string(name) == "soft_l1") base.reset(new ceres::SoftLOneLoss(2.0));
    if (std::string(name) == "arctan") base.reset(new ceres::ArctanLoss(2.0));
    if (std::string(name) == "tukey") base.reset(new ceres::TukeyLoss(2.0));
    base->Evaluate(9.0, ref);
    EXPECT_NEAR(rho[0], 3.0 * ref[0], 1e-12) << name;
    EXPECT_NEAR(rho[1], 3.0 * ref[1], 1e-12) << name;
  }
  c.loss = "none";
  c.weight = 2.0;
  std::unique_ptr<ceres::LossFunction> w(c.MakeLoss());
  ASSERT_NE(w, nullptr);
  double rho[3];
  w->Evaluate(4.0, rho);
  EXPECT_NEAR(rho[0], 8.0, 1e-12);
  c.loss = "l2";
  EXPECT_FALSE(c.IsValid("imu", &why));
  EXPECT_NE(why.find("factors.imu.loss"), std::string::npos);
  c.loss = "none";
  c.weight = 0;
  EXPECT_FALSE(c.IsValid("imu", &why));
  FactorsConfig all;
  EXPECT_TRUE(all.IsValid(&why)) << why;
  EXPECT_FALSE(all.flow.enabled);
  EXPECT_TRUE(all.cylinder.enabled);
  EXPECT_TRUE(all.tags.enabled);
  all.flow.enabled = true;  // not implemented yet: an error, not a silent no-op
  EXPECT_FALSE(all.IsValid(&why));
  EXPECT_NE(why.find("factors.flow.enabled"), std::string::npos) << why;
  // Every family is checked (the wall family's was not).
  FactorsConfig bad_wall;
  bad_wall.wall.loss = "l2";
  EXPECT_FALSE(bad_wall.IsValid(&why));
  EXPECT_NE(why.find("factors.wall.loss"), std::string::npos) << why;
}

}  // namespace
}  // namespace tunnelsam

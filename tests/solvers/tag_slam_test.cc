// TagSLAM-compatible tag SLAM (issue 7): single-view tag poses and TagSLAM's gates on
// synthetic views; the full pipeline on TagSLAM's own regression cases test_1 (one camera,
// a tag with a prior, three discovered), test_21 (four cameras with approximate sync,
// odometry, extrinsics calibrated) and test_22 (approximately synced odometry) against the
// reference.bag TagSLAM wrote: rig trajectory,
// tags and extrinsics within the 1 cm / 0.2 deg, corner RMS at our solution no
// higher than at TagSLAM's; bad inputs give errors naming the file.
#include "solvers/tag_slam.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <random>

#include "core/geometry/so3.h"
#include "factors/tag_corner_factor.h"
#include "frontends/tags/tag_view_pose.h"
#include "tests/test_util.h"

namespace tunnelsam {
namespace {

CameraModel Fisheye() {
  CameraModel cam;
  EXPECT_TRUE(CameraModel::Create(DistortionModel::kEquidistant,
                                  Eigen::Vector4d(465.6, 465.6, 622.6, 513.9),
                                  {-0.023, 0.016, -0.0096, 0.0018}, 1280, 1024, &cam)
                  .ok());
  return cam;
}

TEST(TagViewPose, RecoversThePoseAndMeasuresTheViewingAngle) {
  const CameraModel cam = Fisheye();
  const double l = 0.2;
  for (double tilt_deg : {0.0, 30.0, 60.0, 80.0}) {
    // Tag 1.5 m ahead, facing the camera (its z towards the camera), tilted about its x axis.
    const Pose T(
        Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX())) *
            Eigen::Quaterniond(Eigen::AngleAxisd(tilt_deg * M_PI / 180, Eigen::Vector3d::UnitX())),
        Eigen::Vector3d(0.1, -0.05, 1.5));
    std::array<Eigen::Vector2d, 4> uv;
    for (int k = 0; k < 4; ++k) ASSERT_TRUE(cam.Project(T * TagCornerFactor::Corner(k, l), &uv[k]));
    TagViewPose v;
    ASSERT_TRUE(EstimateTagViewPose(cam, l, uv, &v).ok());
    EXPECT_LT((v.T_cam_tag.p - T.p).norm(), 1e-6) << tilt_deg;
    EXPECT_LT(so3::LogQuat(Eigen::Quaterniond(v.T_cam_tag.q.conjugate() * T.q)).norm(), 1e-6);
    EXPECT_LT(v.rms_px, 1e-6);
    // Angle between the line of sight and the tag plane; the tag centre is 4.3 deg off the
    // optical axis, so it is about 90 - tilt.
    const double expected = std::asin(std::abs(T.R().col(2).dot(T.p.normalized()))) * 180 / M_PI;
    EXPECT_NEAR(v.viewing_angle_deg, expected, 1e-6) << tilt_deg;
    EXPECT_NEAR(v.viewing_angle_deg, 90 - tilt_deg, 5.0) << tilt_deg;
    TagViewGates g;
    g.min_viewing_angle_deg = 12;
    EXPECT_EQ(FailedGate(v, g), tilt_deg > 78 ? "viewing_angle" : "") << tilt_deg;
    g.min_area_px = 1e9;
    EXPECT_NE(FailedGate(v, g), "");
  }
  // A tag behind the camera cannot be estimated.
  std::array<Eigen::Vector2d, 4> bad{};
  for (auto& p : bad) p = Eigen::Vector2d(-1e7, 0);
  TagViewPose v;
  EXPECT_FALSE(EstimateTagViewPose(cam, l, bad, &v).ok());
}

// The hand-written refinement of the best IPPE solution against OpenCV's solvePnPRefineLM
// (which it replaced) on noisy corners: both minimise the same reprojection error in
// normalised coordinates, so they must reach the same pose.
TEST(TagViewPose, RefinementMatchesOpenCvsOnNoisyCorners) {
  const CameraModel cam = Fisheye();
  const double l = 0.2;
  std::mt19937 rng(7);
  std::normal_distribution<double> px(0, 0.5);
  int n = 0;
  for (double tilt_deg : {0.0, 5.0, 20.0, 45.0, 70.0}) {
    for (double dist : {0.6, 1.5, 4.0}) {
      const Pose T(Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX())) *
                       Eigen::Quaterniond(Eigen::AngleAxisd(
                           tilt_deg * M_PI / 180, Eigen::Vector3d(1, 0.3, 0).normalized())),
                   Eigen::Vector3d(0.2, -0.1, dist));
      std::array<Eigen::Vector2d, 4> uv;
      std::vector<cv::Point3d> obj;
      std::vector<cv::Point2d> img;
      for (int k = 0; k < 4; ++k) {
        ASSERT_TRUE(cam.Project(T * TagCornerFactor::Corner(k, l), &uv[k]));
        uv[k] += Eigen::Vector2d(px(rng), px(rng));
        Eigen::Vector3d ray;
        ASSERT_TRUE(cam.Unproject(uv[k], &ray));
        const Eigen::Vector3d c = TagCornerFactor::Corner(k, l);
        obj.emplace_back(c.x(), c.y(), c.z());
        img.emplace_back(ray.x() / ray.z(), ray.y() / ray.z());
      }
      TagViewPose v;
      ASSERT_TRUE(EstimateTagViewPose(cam, l, uv, &v).ok());
      // The previous implementation: OpenCV's IPPE, its best solution refined by OpenCV,
      // then the better of the two by reprojection error.
      std::vector<cv::Mat> rvecs, tvecs;
      ASSERT_EQ(cv::solvePnPGeneric(obj, img, cv::Matx33d::eye(), cv::noArray(), rvecs, tvecs,
                                    false, cv::SOLVEPNP_IPPE),
                2);
      cv::solvePnPRefineLM(obj, img, cv::Matx33d::eye(), cv::noArray(), rvecs[0], tvecs[0]);
      Pose ref;
      double best = 1e300;
      for (int i = 0; i < 2; ++i) {
        cv::Matx33d Rcv;
        cv::Rodrigues(rvecs[i], Rcv);
        Eigen::Matrix3d R;
        for (int r = 0; r < 3; ++r)
          for (int c = 0; c < 3; ++c) R(r, c) = Rcv(r, c);
        const Pose Ti(R, Eigen::Vector3d(tvecs[i].at<double>(0), tvecs[i].at<double>(1),
                                         tvecs[i].at<double>(2)));
        double ss = 0;
        for (int k = 0; k < 4; ++k) {
          const Eigen::Vector3d P = Ti * TagCornerFactor::Corner(k, l);
          ss += (P.head<2>() / P.z() - Eigen::Vector2d(img[k].x, img[k].y)).squaredNorm();
        }
        if (ss < best) {
          best = ss;
          ref = Ti;
        }
      }
      EXPECT_LT((v.T_cam_tag.p - ref.p).norm(), 1e-6 * dist) << tilt_deg << " " << dist;
      EXPECT_LT(so3::LogQuat(Eigen::Quaterniond(v.T_cam_tag.q.conjugate() * ref.q)).norm(), 1e-6)
          << tilt_deg << " " << dist;
      ++n;
    }
  }
  EXPECT_EQ(n, 15);
}

struct Agreement {
  int frames_ours = 0, frames_ref = 0, frames_both = 0;
  double rig_pos = 0, rig_rot_deg = 0, tag_pos = 0, tag_rot_deg = 0;
};

Agreement Compare(const TagSlamSolution& ours, const TagSlamSolution& ref) {
  Agreement a;
  const auto& o = ours.dynamic_bodies.at("rig");
  const auto& r = ref.dynamic_bodies.at("rig");
  a.frames_ours = static_cast<int>(o.size());
  a.frames_ref = static_cast<int>(r.size());
  for (const auto& [t, T] : r) {
    auto it = o.find(t);
    if (it == o.end()) continue;
    ++a.frames_both;
    a.rig_pos += (it->second.p - T.p).norm();
    a.rig_rot_deg += so3::LogQuat(Eigen::Quaterniond(it->second.q.conjugate() * T.q)).norm();
  }
  a.rig_pos /= std::max(1, a.frames_both);
  a.rig_rot_deg *= 180 / M_PI / std::max(1, a.frames_both);
  int n = 0;
  for (const auto& [id, T] : ref.tags) {
    auto it = ours.tags.find(id);
    if (it == ours.tags.end()) continue;
    ++n;
    a.tag_pos += (it->second.p - T.p).norm();
    a.tag_rot_deg += so3::LogQuat(Eigen::Quaterniond(it->second.q.conjugate() * T.q)).norm();
  }
  a.tag_pos /= std::max(1, n);
  a.tag_rot_deg *= 180 / M_PI / std::max(1, n);
  return a;
}

// SolveFrom(TagSLAM's solution) ends within `max_pos` [m] (mean rig position) of our own
// solution at our final cost, and leaves our solution as it was.
void ExpectSolveFromReferenceEndsAtOurs(TagSlam* slam, const TagSlamSolution& ref,
                                        const TagSlamReport& rep, double max_pos,
                                        const std::string& name) {
  const TagSlamSolution before = slam->solution();
  TagSlamSolution from_ref;
  double cost = 0;
  int iterations = -1;
  ASSERT_TRUE(slam->SolveFrom(ref, &from_ref, &cost, &iterations).ok()) << name;
  EXPECT_GE(iterations, 0) << name;
  const Agreement a = Compare(from_ref, slam->solution());
  EXPECT_EQ(a.frames_both, a.frames_ours) << name;
  EXPECT_LT(a.rig_pos, max_pos) << name;
  EXPECT_LT(a.tag_pos, max_pos) << name;
  EXPECT_NEAR(cost, rep.final_cost, 1e-6 * rep.final_cost) << name;
  EXPECT_LT(Compare(before, slam->solution()).rig_pos, 1e-15) << name;
}

// A tagslam_test case solved with the defaults, and TagSLAM's solution from its reference.bag.
struct SolvedCase {
  TagSlamInputs in;
  std::unique_ptr<TagSlam> slam;
  TagSlamReport rep;
  TagSlamSolution ref;
};

// Skips the test without the shared data; callers return on IsSkipped() / HasFatalFailure().
void SolveCase(const std::string& name, SolvedCase* c, const TagSlamConfig& cfg = TagSlamConfig()) {
  const std::string dir = test::SharedDataDir() + "/tagslam_test/" + name;
  if (test::SharedDataDir().empty() || !std::filesystem::exists(dir)) {
    GTEST_SKIP() << "tagslam_test data not found";
  }
  ASSERT_TRUE(LoadTagslamCase(dir, &c->in).ok());
  ASSERT_TRUE(TagSlam::Create(c->in, cfg, &c->slam).ok());
  ASSERT_TRUE(c->slam->Run(&c->rep).ok());
  BagContents bag;
  ASSERT_TRUE(ReadRosBag(dir + "/reference.bag.bz2", &bag).ok());
  ASSERT_TRUE(SolutionFromReferenceBag(bag, c->in, &c->ref).ok());
}

void RunCase(const std::string& name, int min_frames_both, double max_pos, double max_rot_deg,
             double max_rms_excess_px = 1e-4) {
  SolvedCase c;
  SolveCase(name, &c);
  if (testing::Test::IsSkipped() || testing::Test::HasFatalFailure()) return;
  TagSlam* slam = c.slam.get();
  const TagSlamReport& rep = c.rep;
  const TagSlamSolution& ref = c.ref;
  EXPECT_TRUE(rep.converged);
  EXPECT_TRUE(rep.unconstrained.empty());
  const Agreement a = Compare(slam->solution(), ref);
  EXPECT_GE(a.frames_both, min_frames_both) << name;
  EXPECT_LT(a.rig_pos, max_pos) << name;
  EXPECT_LT(a.rig_rot_deg, max_rot_deg) << name;
  EXPECT_LT(a.tag_pos, max_pos) << name;
  EXPECT_LT(a.tag_rot_deg, max_rot_deg) << name;
  const CornerStats at_ours = slam->EvaluateCorners(slam->solution(), false);
  const CornerStats at_ref = slam->EvaluateCorners(ref, true);
  EXPECT_EQ(at_ours.corners, 4 * rep.accepted);
  EXPECT_LE(at_ours.rms_px, at_ref.rms_px + max_rms_excess_px) << name;
  // Our solution is at least as good an optimum of the whole graph (corners, odometry,
  // priors) as TagSLAM's: a lower corner RMS there is paid for elsewhere.
  int kept = -1;
  const double cost_ours = slam->TotalCost(slam->solution());
  const double cost_ref = slam->TotalCost(ref, &kept);
  EXPECT_EQ(kept, 0) << name;
  EXPECT_LE(cost_ours, cost_ref * (1 + 1e-6)) << name;
  EXPECT_NEAR(cost_ours, rep.final_cost, 1e-6 * rep.final_cost) << name;
  TagSlamSolution moved = slam->solution();  // the cost is the given solution's
  ASSERT_FALSE(moved.dynamic_bodies.empty()) << name;
  Pose& some_frame = moved.dynamic_bodies.begin()->second.begin()->second;
  some_frame.p.x() += 0.1;
  EXPECT_GT(slam->TotalCost(moved), cost_ours + 1) << name;
  // Started at TagSLAM's solution, our final batch comes back to ours: one optimum.
  ExpectSolveFromReferenceEndsAtOurs(slam, ref, rep, 1e-4, name);
  EXPECT_LT(at_ours.rms_px, 0.6) << name;  // TAGSLAM.md: 0.51 px on test_1
  // The extrinsics TagSLAM calibrated (test_21: cameras 1-3).
  for (const auto& [cam, T] : ref.cameras) {
    ASSERT_TRUE(slam->solution().cameras.count(cam)) << cam;
    EXPECT_LT((slam->solution().cameras.at(cam).p - T.p).norm(), max_pos) << cam;
  }
  // The solution file reads back exactly.
  const std::string csv = testing::TempDir() + "/" + name + "_solution.csv";
  ASSERT_TRUE(WriteTagSlamSolution(csv, slam->solution()).ok());
  TagSlamSolution back;
  ASSERT_TRUE(ReadTagSlamSolution(csv, &back).ok());
  const Agreement self = Compare(back, slam->solution());
  EXPECT_EQ(self.frames_both, a.frames_ours);
  EXPECT_LT(self.rig_pos, 1e-12);
}

// TagSLAM's own result reproduced to well below a millimetre on its first regression case.
TEST(TagSlam, ReproducesTagslamTest1) { RunCase("test_1", 228, 0.001, 0.01); }
TEST(TagSlam, ReproducesTagslamTest21) { RunCase("test_21", 430, 0.01, 0.2); }
// One camera and T265 odometry stamped up to 0.4 s off the detections, paired by the
// approximate sync (core/io/approximate_sync.h): all 112 of TagSLAM's frames, rig 0.15 cm /
// 0.017 deg from TagSLAM's on average (2.9 cm / 0.96 deg when each detection took the nearest
// odometry message). Our corner RMS is 0.3785 px against 0.3777 at TagSLAM's solution (0.2 %
// higher), but the whole graph's cost is lower at ours (298.696 against 298.731: TagSLAM buys
// its corner residuals with odometry residuals), which RunCase checks; allowed here.
TEST(TagSlam, ReproducesTagslamTest22) { RunCase("test_22", 112, 0.01, 0.2, 1e-3); }

// test_3 (test_2's stereo data with per-frame camera wiggle, some variables unconstrained):
// every frame and detection TagSLAM keeps passes our subgraph gate too. With the subgraph
// solves capped at 10 iterations from Ceres' default trust region, 11 detections (one
// frame) stopped short of convergence above max_subgraph_error and were rejected.
// Both with the fallback subgraph solves stopped at the gate (the default) and run to
// convergence as TagSLAM's (`subgraph_stop_at_gate: false`).
TEST(TagSlam, Test3SubgraphGateKeepsWhatTagslamKeeps) {
  for (bool stop_at_gate : {true, false}) {
    SCOPED_TRACE(stop_at_gate ? "stop at the gate" : "to convergence");
    TagSlamConfig cfg;
    cfg.subgraph_stop_at_gate = stop_at_gate;
    SolvedCase c;
    SolveCase("test_3", &c, cfg);
    if (IsSkipped() || HasFatalFailure()) return;
    const Agreement a = Compare(c.slam->solution(), c.ref);
    EXPECT_EQ(a.frames_ref, 461);
    EXPECT_EQ(a.frames_both, 461);
    EXPECT_EQ(c.rep.rejected.count("subgraph"), 0u);
    EXPECT_EQ(c.rep.accepted, 4270);
    EXPECT_LT(a.rig_pos, 0.001);  // 0.04 cm
    EXPECT_LT(a.rig_rot_deg, 0.03);
    const CornerStats at_ours = c.slam->EvaluateCorners(c.slam->solution(), false);
    const CornerStats at_ref = c.slam->EvaluateCorners(c.ref, true);
    EXPECT_LE(at_ours.rms_px, at_ref.rms_px + 1e-4);
  }
}

// test_14 (the real penstock, fake odometry 1 m / 1 rad): TagSLAM poses every one of the
// 5178 frames, those without a usable detection (66 in the first 2.6 s, before the anchoring
// tag is seen) held by the fake odometry alone; so do we (they were left out).
TEST(TagSlam, Test14PosesEveryFrameTagslamPoses) {
  SolvedCase c;
  SolveCase("test_14", &c);
  if (IsSkipped() || HasFatalFailure()) return;
  const Agreement a = Compare(c.slam->solution(), c.ref);
  EXPECT_EQ(a.frames_ref, 5178);
  EXPECT_EQ(a.frames_ours, 5178);
  EXPECT_EQ(a.frames_both, 5178);
  EXPECT_EQ(c.rep.accepted, 14278);
  EXPECT_LT(a.tag_pos, 0.025);  // 2.19 cm (docs/TAGS.md: test_14's near-free gauge)
}

// test_12 (odometry, adaptive noise, one fixed tag) is where we differ from TagSLAM most
// (rig 1.8 cm mean over all frames, up to 7.6 cm while only odometry holds the rig): our
// graph's cost is lower at our solution than at TagSLAM's, and our final batch started at
// TagSLAM's solution goes back to ours (0.003 cm) in a few iterations — TagSLAM's poses are
// not a stationary point of this graph, so the difference is where its solver stopped.
TEST(TagSlam, Test12DifferenceFromTagslamIsNotASecondOptimum) {
  SolvedCase c;
  SolveCase("test_12", &c);
  if (IsSkipped() || HasFatalFailure()) return;
  const Agreement a = Compare(c.slam->solution(), c.ref);
  EXPECT_EQ(a.frames_both, 4500);
  EXPECT_GT(a.rig_pos, 0.01);  // the difference this test is about (1.76 cm)
  EXPECT_LT(c.rep.final_cost, c.slam->TotalCost(c.ref) - 1);  // 1415.29 against 1424.78
  ExpectSolveFromReferenceEndsAtOurs(c.slam.get(), c.ref, c.rep, 2e-4, "test_12");
}

// Odometry messages without a usable pose (NaN, a zero quaternion) are skipped with a
// warning: their frames are left unsynchronised, the rest solves as before (Ceres aborted on
// a NaN variable before).
TEST(TagSlam, OdometryWithoutAUsablePoseIsSkipped) {
  const std::string dir = test::SharedDataDir() + "/tagslam_test/test_22";
  if (test::SharedDataDir().empty() || !std::filesystem::exists(dir)) {
    GTEST_SKIP() << "tagslam_test data not found";
  }
  TagSlamInputs in;
  ASSERT_TRUE(LoadTagslamCase(dir, &in).ok());
  ASSERT_GT(in.bag.odometry.size(), 60u);
  in.bag.odometry[20].pose.p.x() = std::numeric_limits<double>::quiet_NaN();
  in.bag.odometry[40].pose.q.coeffs().setConstant(std::numeric_limits<double>::quiet_NaN());
  in.bag.odometry[60].pose.q.coeffs().setZero();
  std::unique_ptr<TagSlam> slam;
  ASSERT_TRUE(TagSlam::Create(in, TagSlamConfig(), &slam).ok());
  TagSlamReport rep;
  ASSERT_TRUE(slam->Run(&rep).ok());
  EXPECT_TRUE(rep.converged);
  EXPECT_GE(rep.frames, 105);  // 112 with every message
  EXPECT_LT(rep.frames, 112);
  EXPECT_TRUE(std::isfinite(rep.final_cost));
  for (const auto& [t, T] : slam->solution().dynamic_bodies.at("rig")) {
    ASSERT_TRUE(T.p.allFinite() && T.q.coeffs().allFinite()) << t;
  }
}

TEST(TagSlam, BadInputsAreErrorsNamingTheFile) {
  TagSlamInputs in;
  Status st = LoadTagslamCase("/nonexistent/case", &in);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("/nonexistent/case"), std::string::npos);
  const std::string dir = testing::TempDir() + "/tagslam_bad";
  std::filesystem::create_directories(dir);
  std::ofstream(dir + "/tagslam.yaml") << "bodies: [ {rig: {is_static: false}}\n";  // truncated
  std::ofstream(dir + "/cameras.yaml") << "cam0: {}\n";
  st = LoadTagslamCase(dir, &in);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("tagslam.yaml"), std::string::npos) << st.message();
  // test_1 with no body owning its tags and no default body: an error saying why, no crash.
  const std::string t1 = test::SharedDataDir() + "/tagslam_test/test_1";
  if (!test::SharedDataDir().empty() && std::filesystem::exists(t1)) {
    const std::string d2 = testing::TempDir() + "/tagslam_unknown_tags";
    std::filesystem::create_directories(d2);
    for (const char* f : {"cameras.yaml", "camera_poses.yaml", "tag_detections.bag.bz2"}) {
      std::filesystem::copy_file(t1 + "/" + f, d2 + "/" + f,
                                 std::filesystem::copy_options::overwrite_existing);
    }
    std::ifstream yin(t1 + "/tagslam.yaml");
    std::string yaml((std::istreambuf_iterator<char>(yin)), std::istreambuf_iterator<char>());
    yaml.replace(yaml.find("default_body: perch"), 19, "");
    yaml.replace(yaml.find("- id: 0"), 7, "- id: 77");
    std::ofstream(d2 + "/tagslam.yaml") << yaml;
    TagSlamInputs in2;
    ASSERT_TRUE(LoadTagslamCase(d2, &in2).ok());
    std::unique_ptr<TagSlam> slam;
    ASSERT_TRUE(TagSlam::Create(in2, TagSlamConfig(), &slam).ok());
    TagSlamReport rep;
    st = slam->Run(&rep);
    EXPECT_FALSE(st.ok());
    EXPECT_NE(st.message().find("none of the 772 detections"), std::string::npos) << st.message();
    EXPECT_NE(st.message().find("unknown_tag 772"), std::string::npos) << st.message();
  }
  TagSlamSolution s;
  std::ofstream(dir + "/solution.csv") << "tag,7,0,1,2,3,0,0,0,2\n";  // not a unit quaternion
  st = ReadTagSlamSolution(dir + "/solution.csv", &s);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("solution.csv:1"), std::string::npos) << st.message();
}

}  // namespace
}  // namespace tunnelsam

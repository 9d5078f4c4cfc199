// TagSLAM's tagslam.yaml, cameras.yaml and camera_poses.yaml: every shared tagslam_test
// case reads (tagslam.yaml: bodies, tags, boards, measurements, remaps, squash with values
// checked against the files; each
// camera with intrinsics, rig body and topics; each pose with a proper rotation and a
// square-root information matrix); test_1's values as written in its files; test_14's
// flexible extrinsics (wiggle 0.01); a write/read round trip; bad input names file and line.
#include "core/io/tagslam_io.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "core/geometry/so3.h"
#include "core/io/tag_poses.h"
#include "tests/test_util.h"

namespace tunnelsam {
namespace {

std::string Case(const std::string& name) {
  return test::SharedDataDir() + "/tagslam_test/" + name;
}

TEST(TagslamIo, EverySharedCaseReads) {
  if (test::SharedDataDir().empty() || !std::filesystem::exists(Case(""))) {
    GTEST_SKIP() << "../shared/data/tagslam_test not found";
  }
  int cases = 0;
  for (const auto& e : std::filesystem::directory_iterator(Case(""))) {
    if (!e.is_directory()) continue;
    const std::string dir = e.path().string();
    std::vector<TagslamCamera> cams;
    const Status st = ReadTagslamCameras(dir + "/cameras.yaml", &cams);
    ASSERT_TRUE(st.ok()) << st.message();
    ASSERT_FALSE(cams.empty()) << dir;
    for (const TagslamCamera& c : cams) {
      EXPECT_FALSE(c.rig_body.empty()) << dir << " " << c.calibration.name;
      EXPECT_FALSE(c.tagtopic.empty()) << dir << " " << c.calibration.name;
      EXPECT_GT(c.calibration.model.width(), 0);
    }
    std::vector<TagslamCameraPose> poses;
    const Status sp = ReadTagslamCameraPoses(dir + "/camera_poses.yaml", &poses);
    ASSERT_TRUE(sp.ok()) << sp.message();
    for (const TagslamCameraPose& p : poses) {
      if (!p.T_rig_cam) continue;
      EXPECT_NEAR(p.T_rig_cam->T.q.norm(), 1.0, 1e-12);
      EXPECT_GT(p.T_rig_cam->sqrt_information.diagonal().minCoeff(), 0) << dir << " " << p.camera;
    }
    ++cases;
  }
  EXPECT_EQ(cases, 11);
  std::vector<TagslamCamera> c1;
  ASSERT_TRUE(ReadTagslamCameras(Case("test_1/cameras.yaml"), &c1).ok());
  ASSERT_EQ(c1.size(), 1u);
  EXPECT_EQ(c1[0].calibration.name, "cam0");
  EXPECT_EQ(c1[0].rig_body, "rig");
  EXPECT_EQ(c1[0].tagtopic, "/pg_16061245/tags");
  EXPECT_EQ(c1[0].calibration.model.width(), 1280);
  EXPECT_EQ(c1[0].wiggle_rotation, 0.0);
  std::vector<TagslamCameraPose> p1;
  ASSERT_TRUE(ReadTagslamCameraPoses(Case("test_1/camera_poses.yaml"), &p1).ok());
  ASSERT_EQ(p1.size(), 1u);
  ASSERT_TRUE(p1[0].T_rig_cam);
  EXPECT_LT(p1[0].T_rig_cam->T.p.norm(), 1e-15);
  EXPECT_LT(
      (p1[0].T_rig_cam->sqrt_information - 1e6 * Eigen::Matrix<double, 6, 6>::Identity()).norm(),
      1e-6);
  std::vector<TagslamCamera> c14;
  ASSERT_TRUE(ReadTagslamCameras(Case("test_14/cameras.yaml"), &c14).ok());
  ASSERT_EQ(c14.size(), 4u);
  EXPECT_EQ(c14[0].wiggle_rotation, 0.01);
  EXPECT_EQ(c14[0].wiggle_translation, 0.01);
}

TEST(TagslamIo, TagslamYamlOfEverySharedCase) {
  if (test::SharedDataDir().empty() || !std::filesystem::exists(Case(""))) {
    GTEST_SKIP() << "../shared/data/tagslam_test not found";
  }
  int cases = 0;
  for (const auto& e : std::filesystem::directory_iterator(Case(""))) {
    if (!e.is_directory()) continue;
    TagslamConfig c;
    std::vector<std::string> warnings;
    const Status st = ReadTagslamConfig(e.path().string() + "/tagslam.yaml", &c, &warnings);
    ASSERT_TRUE(st.ok()) << st.message();
    EXPECT_FALSE(c.bodies.empty());
    for (const std::string& w : warnings) std::printf("%s\n", w.c_str());
    EXPECT_TRUE(warnings.empty()) << e.path();  // every key of TagSLAM's files is read
    ++cases;
  }
  EXPECT_EQ(cases, 11);
  TagslamConfig t1;
  ASSERT_TRUE(ReadTagslamConfig(Case("test_1/tagslam.yaml"), &t1).ok());
  EXPECT_EQ(t1.default_body, "perch");
  EXPECT_EQ(t1.minimum_viewing_angle, 12.0);
  EXPECT_EQ(t1.pixel_noise, 1.0);
  EXPECT_EQ(t1.max_subgraph_error, 50.0);
  ASSERT_EQ(t1.bodies.size(), 2u);
  const TagslamBody& perch = t1.bodies[0];
  EXPECT_EQ(perch.name, "perch");
  EXPECT_TRUE(perch.is_static);
  ASSERT_TRUE(perch.pose);
  EXPECT_NEAR(so3::LogQuat(perch.pose->T.q).y(), 1.507963, 1e-12);
  EXPECT_EQ(perch.pose->position_noise, Eigen::Vector3d::Constant(1e-4));
  ASSERT_EQ(perch.tags.size(), 1u);
  EXPECT_EQ(perch.tags[0].id, 0);
  EXPECT_EQ(perch.tags[0].size, 0.225);
  EXPECT_FALSE(t1.bodies[1].is_static);
  EXPECT_EQ(t1.bodies[1].name, "rig");
  TagslamConfig t13;
  ASSERT_TRUE(ReadTagslamConfig(Case("test_13/tagslam.yaml"), &t13).ok());
  EXPECT_EQ(t13.bodies.size(), 17u);
  int boards = 0;
  for (const TagslamBody& b : t13.bodies) boards += b.board.has_value();
  EXPECT_EQ(boards, 16);
  ASSERT_TRUE(t13.bodies[1].board);
  EXPECT_EQ(t13.bodies[1].board->tag_start_id, 6);
  EXPECT_EQ(t13.bodies[1].board->tag_rows, 2);
  EXPECT_EQ(t13.bodies[1].board->tag_columns, 3);
  EXPECT_EQ(t13.distances.size(), 14u);
  EXPECT_EQ(t13.distances[0].tag1, 24);
  EXPECT_EQ(t13.distances[0].distance, 6.017);
  EXPECT_EQ(t13.distances[0].noise, 0.0002);
  EXPECT_EQ(t13.coordinates.size(), 21u);
  EXPECT_EQ(t13.coordinates[0].tag, 6);
  EXPECT_EQ(t13.coordinates[0].length, 2.070);
  ASSERT_EQ(t13.squash.size(), 40u);
  EXPECT_EQ(t13.squash[0].t_ns, 1527206556891942748LL);  // all nine decimals kept
  EXPECT_EQ(t13.squash[0].tags, std::vector<int>{85});
  TagslamConfig t14;
  ASSERT_TRUE(ReadTagslamConfig(Case("test_14/tagslam.yaml"), &t14).ok());
  ASSERT_EQ(t14.planes.size(), 1u);
  EXPECT_EQ(t14.planes[0].tags.size(), 32u);
  EXPECT_EQ(t14.planes[0].distance, 0.7);
  EXPECT_EQ(t14.bodies[1].fake_odom_translation_noise.value_or(0), 1.0);
  TagslamConfig t11;
  ASSERT_TRUE(ReadTagslamConfig(Case("test_11/tagslam.yaml"), &t11).ok());
  ASSERT_EQ(t11.remaps.size(), 2u);
  EXPECT_EQ(t11.remaps[0].id, 20);
  EXPECT_EQ(t11.remaps[0].remap_id, 420);
  EXPECT_EQ(t11.remaps[0].start_ns, 1541686885999522770LL);
  EXPECT_EQ(t11.bodies[0].ignore_tags.size(), 10u);
  EXPECT_EQ(t11.bodies[0].override_tag_position_noise.value_or(0), 0.1);
}

TEST(TagslamIo, RoundTripAndBadInput) {
  const std::string dir = test::TempDir("tagslam_io");
  TagslamCameraPose a;
  a.camera = "cam0";
  TagslamPose p;
  p.T = Pose(Eigen::Quaterniond(Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized())),
             Eigen::Vector3d(0.1, -0.2, 0.3));
  for (int i = 0; i < 6; ++i) {
    for (int j = 0; j < 6; ++j) p.sqrt_information(i, j) = (i == j ? 100 : 0) + 0.1 * i + 0.01 * j;
  }
  a.T_rig_cam = p;
  TagslamCameraPose b;
  b.camera = "cam1";  // no pose: to be calibrated
  ASSERT_TRUE(WriteTagslamCameraPoses(dir + "/camera_poses.yaml", {a, b}).ok());
  std::vector<TagslamCameraPose> back;
  std::vector<std::string> warnings;
  ASSERT_TRUE(ReadTagslamCameraPoses(dir + "/camera_poses.yaml", &back, &warnings).ok());
  ASSERT_EQ(back.size(), 2u);
  ASSERT_TRUE(back[0].T_rig_cam);
  EXPECT_FALSE(back[1].T_rig_cam);
  EXPECT_LT((back[0].T_rig_cam->T.p - p.T.p).norm(), 1e-11);
  EXPECT_LT(back[0].T_rig_cam->T.q.angularDistance(p.T.q), 1e-11);
  EXPECT_LT((back[0].T_rig_cam->sqrt_information - p.sqrt_information).norm(), 1e-9);
  EXPECT_EQ(warnings.size(), 1u);  // cam1 has no pose
  // Bad input: a 5-number R, a missing position coordinate, a missing file.
  std::ofstream(dir + "/bad.yaml") << "cam0:\n  pose:\n    position: {x: 0, y: 0, z: 0}\n"
                                      "    rotation: {x: 0, y: 0, z: 0}\n    R: [1, 2, 3, 4, 5]\n";
  Status st = ReadTagslamCameraPoses(dir + "/bad.yaml", &back);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("bad.yaml:5"), std::string::npos) << st.message();
  std::ofstream(dir + "/bad2.yaml") << "cam0:\n  pose:\n    position: {x: 0, y: 0}\n"
                                       "    rotation: {x: 0, y: 0, z: 0}\n";
  st = ReadTagslamCameraPoses(dir + "/bad2.yaml", &back);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("bad2.yaml"), std::string::npos) << st.message();
  EXPECT_FALSE(ReadTagslamCameraPoses(dir + "/missing.yaml", &back).ok());
  // A finite rotation vector whose norm overflows (found by mutating test_22's files: Ceres
  // aborted on the NaN quaternion); NaN spelled out.
  std::ofstream(dir + "/bad3.yaml") << "cam0:\n  pose:\n    position: {x: 0, y: 0, z: 0}\n"
                                       "    rotation: {x: -1, y: -1e308, z: 0}\n";
  st = ReadTagslamCameraPoses(dir + "/bad3.yaml", &back);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("bad3.yaml:4"), std::string::npos) << st.message();
  EXPECT_NE(st.message().find("rotation"), std::string::npos) << st.message();
  std::ofstream(dir + "/bad4.yaml") << "cam0:\n  pose:\n    position: {x: 0, y: .nan, z: 0}\n"
                                       "    rotation: {x: 0, y: 0, z: 0}\n";
  st = ReadTagslamCameraPoses(dir + "/bad4.yaml", &back);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("bad4.yaml"), std::string::npos) << st.message();
  // tagslam.yaml: a board body without its board, a corner out of range, a bad time.
  TagslamConfig tc;
  std::ofstream(dir + "/t1.yaml") << "bodies:\n - b:\n     is_static: true\n     type: board\n";
  st = ReadTagslamConfig(dir + "/t1.yaml", &tc);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("t1.yaml:3"), std::string::npos) << st.message();
  std::ofstream(dir + "/t2.yaml")
      << "bodies:\n - b:\n     is_static: true\ndistance_measurements:\n - d:\n"
         "     tag1: 1\n     tag2: 2\n     corner1: 4\n     corner2: 0\n"
         "     distance: 1\n     noise: 0.1\n";
  st = ReadTagslamConfig(dir + "/t2.yaml", &tc);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("corners 0..3"), std::string::npos) << st.message();
  int64_t ns = 0;
  EXPECT_TRUE(ParseTimeNs("12.5", &ns).ok());
  EXPECT_EQ(ns, 12'500'000'000LL);
  EXPECT_FALSE(ParseTimeNs("12.5e3", &ns).ok());
  EXPECT_FALSE(ParseTimeNs("-1", &ns).ok());
  std::vector<TagslamCamera> cams;
  std::ofstream(dir + "/cams.yaml") << "cam0:\n  camera_model: pinhole\n"
                                       "  intrinsics: [400, 400, 320, 240]\n"
                                       "  distortion_model: radtan\n"
                                       "  distortion_coeffs: [0, 0, 0, 0]\n"
                                       "  resolution: [640, 480]\n";
  st = ReadTagslamCameras(dir + "/cams.yaml", &cams);
  ASSERT_FALSE(st.ok());  // no rig_body
  EXPECT_NE(st.message().find("rig_body"), std::string::npos) << st.message();
}

// Our poses.yaml writer's output reads back through the tagslam.yaml reader (TagSLAM's
// re-loadable form): body, tag ids, sizes, poses and sigmas; tag_corners.txt lines.
TEST(TagslamIo, PosesYamlReadsBackAndCornersTxt) {
  const std::string dir = test::TempDir("tagslam_poses");
  std::vector<TagPose> tags(2);
  tags[0].id = 7;
  tags[0].size = 0.165;
  tags[0].T_body_tag = Pose(Eigen::Quaterniond(Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitY())),
                            Eigen::Vector3d(1, 2, 3));
  tags[1].id = 9;
  tags[1].size = 0.2;
  tags[1].position_sigma = Eigen::Vector3d(0.01, 0.02, 0.03);
  tags[1].rotation_sigma = Eigen::Vector3d(0.001, 0.002, 0.003);
  ASSERT_TRUE(WriteTagPosesYaml(dir + "/poses.yaml", "tunnel", tags).ok());
  TagslamConfig c;
  std::vector<std::string> warnings;
  const Status st = ReadTagslamConfig(dir + "/poses.yaml", &c, &warnings);
  ASSERT_TRUE(st.ok()) << st.message();
  EXPECT_TRUE(warnings.empty());
  ASSERT_EQ(c.bodies.size(), 1u);
  EXPECT_EQ(c.bodies[0].name, "tunnel");
  ASSERT_EQ(c.bodies[0].tags.size(), 2u);
  const TagslamTag& t0 = c.bodies[0].tags[0];
  EXPECT_EQ(t0.id, 7);
  EXPECT_EQ(t0.size, 0.165);
  ASSERT_TRUE(t0.pose);
  EXPECT_LT((t0.pose->T.p - tags[0].T_body_tag.p).norm(), 1e-9);
  EXPECT_LT(t0.pose->T.q.angularDistance(tags[0].T_body_tag.q), 1e-9);
  EXPECT_TRUE(t0.pose->position_noise.isZero());
  ASSERT_TRUE(c.bodies[0].tags[1].pose);
  EXPECT_LT((c.bodies[0].tags[1].pose->position_noise - tags[1].position_sigma).norm(), 1e-12);
  EXPECT_LT((c.bodies[0].tags[1].pose->rotation_noise - tags[1].rotation_sigma).norm(), 1e-12);
  TagCornerRecord r;
  r.t_ns = 1530733607618506167LL;
  r.tag_id = 3;
  r.camera = 1;
  r.corner = 2;
  r.uv = Eigen::Vector2d(12.25, 800.5);
  ASSERT_TRUE(WriteTagCornersTxt(dir + "/tag_corners.txt", {r}).ok());
  std::ifstream f(dir + "/tag_corners.txt");
  std::string line;
  ASSERT_TRUE(std::getline(f, line));
  EXPECT_EQ(line, "1530733607.618506167 3 1 2 12.2500 800.5000");
}

}  // namespace
}  // namespace tunnelsam

// ROS1 bags through librosbag-storage: tagslam_test's test_1 detection bag (bzip2 as
// shipped) — 269 ApriltagArrayStamped messages on one camera topic with TAGSLAM.md's 772
// detections, corners within 2 px of the 1280x1024 image (a tag at the border has
// extrapolated corners) around their centre; its reference.bag (TagSLAM's output) — the
// rig's odometry per frame and the final /tf with rig->cam0 and the perch's tag; bad input
// (missing file, corrupt bzip2, not a bag) is an error naming the file.
#include "core/io/ros_bag.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <set>

#include "tests/test_util.h"

namespace tunnelsam {
namespace {

TEST(RosBag, TagslamDetectionsAndReference) {
  const std::string dir = test::SharedDataDir() + "/tagslam_test/test_1";
  if (test::SharedDataDir().empty() || !std::filesystem::exists(dir)) {
    GTEST_SKIP() << dir << " not found";
  }
  BagContents b;
  Status st = ReadRosBag(dir + "/tag_detections.bag.bz2", &b);
  ASSERT_TRUE(st.ok()) << st.message();
  ASSERT_EQ(b.tag_arrays.size(), 269u);
  EXPECT_TRUE(b.skipped_by_type.empty());
  size_t tags = 0;
  std::set<int> ids;
  int64_t prev = 0;
  for (const BagTagArray& a : b.tag_arrays) {
    EXPECT_EQ(a.topic, "/pg_16061245/tags");
    EXPECT_GE(a.stamp_ns, prev);
    prev = a.stamp_ns;
    for (const BagTag& t : a.tags) {
      ++tags;
      ids.insert(t.id);
      Eigen::Vector2d mean = Eigen::Vector2d::Zero();
      for (const Eigen::Vector2d& c : t.corners) {
        EXPECT_TRUE(c.x() > -2 && c.x() < 1282 && c.y() > -2 && c.y() < 1026) << c.transpose();
        mean += 0.25 * c;
      }
      EXPECT_LT((mean - t.center).norm(), 5.0);  // the centre lies inside its corners
    }
  }
  EXPECT_EQ(tags, 772u);  // TAGSLAM.md's count for test_1
  std::printf("test_1 detections: %zu arrays, %zu tags, ids %zu, first stamp %lld ns\n",
              b.tag_arrays.size(), tags, ids.size(),
              static_cast<long long>(b.tag_arrays.front().stamp_ns));
  BagContents r;
  st = ReadRosBag(dir + "/reference.bag.bz2", &r);
  ASSERT_TRUE(st.ok()) << st.message();
  size_t rig = 0;
  for (const BagOdometry& o : r.odometry) rig += o.topic == "/tagslam/odom/body_rig";
  EXPECT_GT(rig, 200u);
  std::set<std::string> children;
  for (const BagTransform& t : r.transforms) children.insert(t.frame_id + "->" + t.child_frame_id);
  EXPECT_TRUE(children.count("rig->cam0")) << children.size();
  std::printf(
      "test_1 reference: %zu odometry messages (%zu of the rig), %zu transforms, %zu "
      "frame pairs\n",
      r.odometry.size(), rig, r.transforms.size(), children.size());
}

TEST(RosBag, BadInputNamesTheFile) {
  const std::string dir = test::TempDir("ros_bag");
  BagContents b;
  Status st = ReadRosBag(dir + "/missing.bag", &b);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("missing.bag"), std::string::npos);
  std::ofstream(dir + "/junk.bag.bz2") << "BZh9 this is not bzip2 data";
  st = ReadRosBag(dir + "/junk.bag.bz2", &b);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("junk.bag.bz2"), std::string::npos) << st.message();
  std::ofstream(dir + "/text.bag") << "#ROSBAG V2.0\nnot really\n";
  st = ReadRosBag(dir + "/text.bag", &b);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("text.bag"), std::string::npos) << st.message();
}

}  // namespace
}  // namespace tunnelsam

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

// One byte of test_22's detection bag changed (0 -> 30 at offset 125093, the minimum of a
// random-bytes mutation that crashed the process, tests/apps/tags_fuzz_test.cc): Debian's
// librosbag_storage reads out of bounds on it (SIGSEGV in Bag::readHeaderFromBuffer). The
// bag is read in a child process, so this is an error naming the file, this process lives
// on, and the intact bag reads the same through the child as before.
TEST(RosBag, ACorruptIndexIsAnErrorNotACrash) {
  const std::string src = test::SharedDataDir() + "/tagslam_test/test_22/tag_detections.bag.bz2";
  if (test::SharedDataDir().empty() || !std::filesystem::exists(src)) {
    GTEST_SKIP() << src << " not found";
  }
  const std::string dir = test::TempDir("ros_bag_corrupt");
  ASSERT_TRUE(Bunzip2(src, dir + "/intact.bag").ok());
  std::string bytes = test::ReadFileBytes(dir + "/intact.bag");
  ASSERT_EQ(bytes.size(), 132956u);
  ASSERT_EQ(bytes[125093], '\0');
  bytes[125093] = 30;
  std::ofstream(dir + "/corrupt.bag", std::ios::binary) << bytes;
  BagContents b;
  Status st = ReadRosBag(dir + "/corrupt.bag", &b);
  ASSERT_FALSE(st.ok());
  // The out-of-bounds read is undefined: it crashed the reading process in the fuzz run and
  // alone here ("corrupt bag: ... crashed librosbag_storage"), and read garbage that the
  // library then rejected ("Required 'op' field missing") after other tests had run. Either
  // way: an error naming the file, no partial contents.
  EXPECT_NE(st.message().find("corrupt.bag: "), std::string::npos) << st.message();
  std::printf("corrupt bag: %s\n", st.message().c_str());
  EXPECT_TRUE(b.tag_arrays.empty());
  // The child's contents arrive whole: the intact copy reads as the shipped bag does.
  BagContents a, z;
  ASSERT_TRUE(ReadRosBag(dir + "/intact.bag", &a).ok());
  ASSERT_TRUE(ReadRosBag(src, &z).ok());
  ASSERT_EQ(a.tag_arrays.size(), z.tag_arrays.size());
  ASSERT_EQ(a.odometry.size(), z.odometry.size());
  ASSERT_GT(a.odometry.size(), 100u);
  for (size_t i = 0; i < a.tag_arrays.size(); ++i) {
    ASSERT_EQ(a.tag_arrays[i].tags.size(), z.tag_arrays[i].tags.size());
    EXPECT_EQ(a.tag_arrays[i].topic, z.tag_arrays[i].topic);
    EXPECT_EQ(a.tag_arrays[i].stamp_ns, z.tag_arrays[i].stamp_ns);
    EXPECT_EQ(a.tag_arrays[i].sequence, z.tag_arrays[i].sequence);
    for (size_t k = 0; k < a.tag_arrays[i].tags.size(); ++k) {
      EXPECT_EQ(a.tag_arrays[i].tags[k].id, z.tag_arrays[i].tags[k].id);
      EXPECT_EQ(a.tag_arrays[i].tags[k].family, z.tag_arrays[i].tags[k].family);
      EXPECT_EQ(a.tag_arrays[i].tags[k].corners[3], z.tag_arrays[i].tags[k].corners[3]);
    }
  }
  const BagOdometry &oa = a.odometry.back(), &oz = z.odometry.back();
  EXPECT_EQ(oa.child_frame_id, oz.child_frame_id);
  EXPECT_EQ(oa.pose.p, oz.pose.p);
  EXPECT_EQ(oa.pose.q.coeffs(), oz.pose.q.coeffs());
  EXPECT_EQ(oa.pose_covariance, oz.pose_covariance);
  EXPECT_EQ(oa.twist, oz.twist);
}

}  // namespace
}  // namespace tunnelsam

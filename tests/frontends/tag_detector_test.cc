// Golden test against libapriltag's own regression data (../shared/data/
// apriltag_test_images: three NASA photos and the detections upstream's test_detection.c
// expects), with upstream's settings (tag36h11, decimate 1, no edge refinement, images
// decoded by libapriltag's pjpeg like upstream): every expected detection is found, no
// other, ids equal, and the corners agree within upstream's criterion (|dx|, |dy| <= 0.1 px)
// — all but two of the 188: Debian 12's libapriltag is 3.3.0 and the expected files come
// from a later upstream commit (they were re-generated twice as the quad fitting changed);
// those two corners are 0.106 and 0.140 px off, identically with OpenCV's JPEG decoder,
// so the decoder is not the cause. The test allows at most two corners beyond 0.1 px and
// none beyond 0.15 px, and prints them. Our default contrast threshold
// (min_white_black_diff 25 instead of upstream's 5) must find the same detections with the
// same corners. Also: config validation and bad images.
#include "frontends/tags/tag_detector.h"

#include <apriltag/common/image_u8.h>
#include <apriltag/common/pjpeg.h>
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "tests/test_util.h"

namespace tunnelsam {
namespace {

std::vector<TagDetection> ReadExpected(const std::string& path) {
  std::vector<TagDetection> out;
  std::ifstream f(path);
  std::string line;
  while (std::getline(f, line)) {
    if (line.empty()) continue;
    TagDetection t;
    double p[8];
    const int n = std::sscanf(line.c_str(), "%d, (%lf %lf), (%lf %lf), (%lf %lf), (%lf %lf)", &t.id,
                              &p[0], &p[1], &p[2], &p[3], &p[4], &p[5], &p[6], &p[7]);
    EXPECT_EQ(n, 9) << path << ": " << line;
    for (int k = 0; k < 4; ++k) t.corners[k] = Eigen::Vector2d(p[2 * k], p[2 * k + 1]);
    out.push_back(t);
  }
  return out;
}

TagDetectorConfig Upstream() {
  TagDetectorConfig c;
  c.decimate = 1;
  c.refine_edges = false;
  c.min_white_black_diff = 5;  // libapriltag's default (ours is 25)
  return c;
}

TEST(TagDetector, GoldenDetectionsOfLibapriltagsRegressionImages) {
  const std::string dir = test::SharedDataDir() + "/apriltag_test_images";
  if (test::SharedDataDir().empty() || !std::filesystem::exists(dir)) {
    GTEST_SKIP() << "../shared/data/apriltag_test_images not found";
  }
  std::unique_ptr<TagDetector> det, det_contrast;
  ASSERT_TRUE(TagDetector::Create(Upstream(), &det).ok());
  // Upstream's settings with our contrast threshold (tiles spanning fewer grey levels are
  // skipped): it must find the same detections with the same corners.
  TagDetectorConfig contrast = Upstream();
  contrast.min_white_black_diff = TagDetectorConfig().min_white_black_diff;
  ASSERT_GT(contrast.min_white_black_diff, 5);
  ASSERT_TRUE(TagDetector::Create(contrast, &det_contrast).ok());
  int images = 0, expected_total = 0;
  double worst = 0, worst_norm = 0, worst_cv = 0;
  int beyond = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    if (e.path().extension() != ".jpg") continue;
    const std::string jpg = e.path().string();
    const std::vector<TagDetection> expected =
        ReadExpected(e.path().parent_path() / (e.path().stem().string() + ".txt"));
    ASSERT_FALSE(expected.empty()) << jpg;
    int err = 0;
    pjpeg_t* pj = pjpeg_create_from_file(jpg.c_str(), 0, &err);
    ASSERT_TRUE(pj) << jpg << ": pjpeg error " << err;
    image_u8_t* im = pjpeg_to_u8_baseline(pj);
    std::vector<TagDetection> got, got_contrast;
    ASSERT_TRUE(det->Detect({im->width, im->height, im->stride, im->buf}, &got).ok());
    ASSERT_TRUE(
        det_contrast->Detect({im->width, im->height, im->stride, im->buf}, &got_contrast).ok());
    image_u8_destroy(im);
    ASSERT_EQ(got_contrast.size(), got.size()) << jpg;
    for (size_t i = 0; i < got.size(); ++i) {
      EXPECT_EQ(got_contrast[i].id, got[i].id) << jpg << " #" << i;
      for (int k = 0; k < 4; ++k) {
        EXPECT_LE((got_contrast[i].corners[k] - got[i].corners[k]).norm(), 1e-9)
            << jpg << " #" << i << " corner " << k;
      }
    }
    pjpeg_destroy(pj);
    ASSERT_EQ(got.size(), expected.size()) << jpg;
    for (size_t i = 0; i < got.size(); ++i) {
      EXPECT_EQ(got[i].id, expected[i].id) << jpg << " #" << i;
      for (int k = 0; k < 4; ++k) {
        const Eigen::Vector2d d = got[i].corners[k] - expected[i].corners[k];
        worst = std::max(worst, d.cwiseAbs().maxCoeff());
        worst_norm = std::max(worst_norm, d.norm());
        if (d.cwiseAbs().maxCoeff() > 0.1) {
          ++beyond;
          std::printf("%s #%zu corner %d: %.3f px off\n", e.path().filename().c_str(), i, k,
                      d.cwiseAbs().maxCoeff());
        }
        EXPECT_LE(d.cwiseAbs().maxCoeff(), 0.15) << jpg << " #" << i << " corner " << k;
      }
    }
    // OpenCV's decoder: same tags; corner differences measured.
    const cv::Mat grey = cv::imread(jpg, cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(grey.empty()) << jpg;
    std::vector<TagDetection> cv_got;
    ASSERT_TRUE(
        det->Detect({grey.cols, grey.rows, static_cast<int>(grey.step), grey.data}, &cv_got).ok());
    EXPECT_EQ(cv_got.size(), expected.size()) << jpg;
    for (const TagDetection& t : cv_got) {
      double best = 1e9;
      for (const TagDetection& x : expected) {
        if (x.id != t.id) continue;
        double m = 0;
        for (int k = 0; k < 4; ++k) m = std::max(m, (t.corners[k] - x.corners[k]).norm());
        best = std::min(best, m);
      }
      worst_cv = std::max(worst_cv, best);
    }
    ++images;
    expected_total += static_cast<int>(expected.size());
  }
  EXPECT_EQ(images, 3);
  EXPECT_EQ(expected_total, 47);
  EXPECT_LE(beyond, 2);
  std::printf(
      "%d images, %d expected detections: largest corner coordinate difference %.3f px "
      "(distance %.3f px; pjpeg, upstream's decoder); largest corner distance with OpenCV's "
      "decoder %.3f px\n",
      images, expected_total, worst, worst_norm, worst_cv);
}

TEST(TagDetector, ConfigAndBadImages) {
  TagDetectorConfig c;
  std::string why;
  EXPECT_TRUE(c.IsValid(&why));
  c.family = "tag99h1";
  EXPECT_FALSE(c.IsValid(&why));
  EXPECT_NE(why.find("tag99h1"), std::string::npos);
  std::unique_ptr<TagDetector> det;
  EXPECT_FALSE(TagDetector::Create(c, &det).ok());
  c = TagDetectorConfig();
  c.decimate = 0.5;
  EXPECT_FALSE(c.IsValid(&why));
  c = TagDetectorConfig();
  c.min_white_black_diff = -1;
  EXPECT_FALSE(c.IsValid(&why));
  EXPECT_NE(why.find("min_white_black_diff"), std::string::npos);
  ASSERT_TRUE(TagDetector::Create(TagDetectorConfig(), &det).ok());
  std::vector<TagDetection> out;
  EXPECT_FALSE(det->Detect({}, &out).ok());
  std::vector<uint8_t> buf(100 * 80, 128);
  EXPECT_FALSE(det->Detect({100, 80, 50, buf.data()}, &out).ok());  // stride < width
  ASSERT_TRUE(det->Detect({100, 80, 100, buf.data()}, &out).ok());  // flat grey: no tags
  EXPECT_TRUE(out.empty());
}

}  // namespace
}  // namespace tunnelsam

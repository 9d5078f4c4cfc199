// AprilTag detection with Debian's libapriltag (issue 7): a detector built once for a family
// and its settings, run on 8-bit grey images. libapriltag stays private to the frontends
// library (its headers define short global names); callers see Eigen and plain structs.
// Corner order and pixel convention are libapriltag's: p[0..3] counter-clockwise in the
// image starting at the tag's (-1, 1) corner, pixel centres at integer + 0.5.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/common/status.h"

struct apriltag_detector;
struct apriltag_family;

namespace tunnelsam {

struct TagDetectorConfig {
  std::string family = "tag36h11";  // tag16h5 tag25h9 tag36h10 tag36h11 tagCircle21h7
                                    // tagCircle49h12 tagCustom48h12 tagStandard41h12
                                    // tagStandard52h13
  double decimate = 1.0;            // quad_decimate (> 1: faster, loses small tags)
  // qtp.min_white_black_diff: libapriltag thresholds each 4 x 4 tile at the middle of its
  // neighbourhood's min and max only if they differ by this many grey levels; flatter tiles
  // are skipped. libapriltag's default is 5, which on the simulator's noisy, dark tunnel
  // walls turns pixel noise into thousands of candidate edges. 25 finds exactly the same
  // detections with the same corners on every image of both rendered tag flights (3448
  // images, 1152 detections; tags start to drop out at 50) and on libapriltag's regression
  // photos, in a fifth of the time (bench/tunnel_tags_bench.sh: p50 26.5-27.4 -> 5.9 ms per
  // 640 x 512 image; docs/TAGS.md). Lower it for images whose tags have less contrast than
  // that (dim, misty, far).
  int min_white_black_diff = 25;
  double blur = 0.0;                // quad_sigma: Gaussian blur sigma [px], < 0 sharpens
  bool refine_edges = true;         // snap quad edges to strong gradients
  double decode_sharpening = 0.25;  // sharpening of the decoded bits
  int max_bit_errors = 2;           // bits corrected (libapriltag's default 2)
  double min_area = 0;              // drop detections smaller than this [px^2]
  double min_decision_margin = 0;   // drop detections below this decision margin
  int threads = 1;

  bool IsValid(std::string* why) const;
  template <class V>
  void Visit(V& v) {
    v("family", family, "tag family (tag36h11, tag25h9, tag16h5, tagStandard41h12, ...)");
    v("decimate", decimate, "quad_decimate: detect on an image decimated by this factor");
    v("min_white_black_diff", min_white_black_diff,
      "threshold a tile only if its neighbourhood spans this many grey levels (libapriltag: 5)");
    v("blur", blur, "quad_sigma: Gaussian blur sigma before quad detection [px]");
    v("refine_edges", refine_edges, "refine quad edges on the full-resolution gradient");
    v("decode_sharpening", decode_sharpening, "sharpening of the decoded bit samples");
    v("max_bit_errors", max_bit_errors, "bit errors corrected per tag (0..3)");
    v("min_area", min_area, "drop detections smaller than this [px^2]");
    v("min_decision_margin", min_decision_margin, "drop detections below this margin");
    v("threads", threads, "detector threads");
  }
};

struct TagDetection {
  int id = -1;
  int hamming = 0;             // bit errors corrected
  double decision_margin = 0;  // libapriltag's decode quality
  std::array<Eigen::Vector2d, 4> corners;
  Eigen::Vector2d center = Eigen::Vector2d::Zero();
  double area = 0;  // of the corner quadrilateral [px^2]
};

// A row-major 8-bit grey image (not owned).
struct GreyImageView {
  int width = 0, height = 0, stride = 0;
  const uint8_t* data = nullptr;
};

class TagDetector {
 public:
  static Status Create(const TagDetectorConfig& config, std::unique_ptr<TagDetector>* out);
  ~TagDetector();
  TagDetector(const TagDetector&) = delete;
  TagDetector& operator=(const TagDetector&) = delete;

  // Detections sorted by id, then by corners (libapriltag's order is not deterministic
  // across thread counts). An error for an empty or malformed image.
  Status Detect(const GreyImageView& image, std::vector<TagDetection>* out) const;
  const TagDetectorConfig& config() const { return config_; }

 private:
  TagDetector() = default;
  TagDetectorConfig config_;
  apriltag_detector* detector_ = nullptr;
  apriltag_family* family_ = nullptr;
  void (*destroy_family_)(apriltag_family*) = nullptr;
};

}  // namespace tunnelsam

#include "frontends/tags/tag_detector.h"

#include <apriltag/apriltag.h>
#include <apriltag/tag16h5.h>
#include <apriltag/tag25h9.h>
#include <apriltag/tag36h10.h>
#include <apriltag/tag36h11.h>
#include <apriltag/tagCircle21h7.h>
#include <apriltag/tagCircle49h12.h>
#include <apriltag/tagCustom48h12.h>
#include <apriltag/tagStandard41h12.h>
#include <apriltag/tagStandard52h13.h>

#include <algorithm>
#include <cmath>

namespace tunnelsam {
namespace {

struct FamilyEntry {
  const char* name;
  apriltag_family_t* (*create)();
  void (*destroy)(apriltag_family_t*);
};

const FamilyEntry kFamilies[] = {
    {"tag16h5", tag16h5_create, tag16h5_destroy},
    {"tag25h9", tag25h9_create, tag25h9_destroy},
    {"tag36h10", tag36h10_create, tag36h10_destroy},
    {"tag36h11", tag36h11_create, tag36h11_destroy},
    {"tagCircle21h7", tagCircle21h7_create, tagCircle21h7_destroy},
    {"tagCircle49h12", tagCircle49h12_create, tagCircle49h12_destroy},
    {"tagCustom48h12", tagCustom48h12_create, tagCustom48h12_destroy},
    {"tagStandard41h12", tagStandard41h12_create, tagStandard41h12_destroy},
    {"tagStandard52h13", tagStandard52h13_create, tagStandard52h13_destroy},
};

const FamilyEntry* FindFamily(const std::string& name) {
  for (const FamilyEntry& f : kFamilies) {
    if (name == f.name) return &f;
  }
  return nullptr;
}

double QuadArea(const std::array<Eigen::Vector2d, 4>& c) {
  double a = 0;  // shoelace
  for (int i = 0; i < 4; ++i) {
    const Eigen::Vector2d& p = c[i];
    const Eigen::Vector2d& q = c[(i + 1) % 4];
    a += p.x() * q.y() - q.x() * p.y();
  }
  return std::abs(0.5 * a);
}

}  // namespace

bool TagDetectorConfig::IsValid(std::string* why) const {
  auto fail = [&](const std::string& w) {
    if (why) *why = "tags: " + w;
    return false;
  };
  if (!FindFamily(family)) return fail("unknown family '" + family + "'");
  if (!(decimate >= 1)) return fail("decimate must be >= 1");
  if (min_white_black_diff < 0 || min_white_black_diff > 255) {
    return fail("min_white_black_diff must be 0..255");
  }
  if (!std::isfinite(blur)) return fail("blur must be finite");
  if (!(decode_sharpening >= 0)) return fail("decode_sharpening must be >= 0");
  if (max_bit_errors < 0 || max_bit_errors > 3) return fail("max_bit_errors must be 0..3");
  if (!(min_area >= 0) || !(min_decision_margin >= 0)) return fail("minimums must be >= 0");
  if (threads < 1) return fail("threads must be >= 1");
  return true;
}

Status TagDetector::Create(const TagDetectorConfig& config, std::unique_ptr<TagDetector>* out) {
  std::string why;
  if (!config.IsValid(&why)) return Status::Error(why);
  const FamilyEntry* f = FindFamily(config.family);
  std::unique_ptr<TagDetector> d(new TagDetector);
  d->config_ = config;
  d->family_ = f->create();
  d->destroy_family_ = f->destroy;
  d->detector_ = apriltag_detector_create();
  if (!d->family_ || !d->detector_) return Status::Error("tags: libapriltag allocation failed");
  apriltag_detector_add_family_bits(d->detector_, d->family_, config.max_bit_errors);
  d->detector_->quad_decimate = static_cast<float>(config.decimate);
  d->detector_->quad_sigma = static_cast<float>(config.blur);
  d->detector_->qtp.min_white_black_diff = config.min_white_black_diff;
  d->detector_->refine_edges = config.refine_edges;
  d->detector_->decode_sharpening = config.decode_sharpening;
  d->detector_->nthreads = config.threads;
  *out = std::move(d);
  return Status::Ok();
}

TagDetector::~TagDetector() {
  if (detector_) apriltag_detector_destroy(detector_);
  if (family_ && destroy_family_) destroy_family_(family_);
}

Status TagDetector::Detect(const GreyImageView& image, std::vector<TagDetection>* out) const {
  out->clear();
  if (!image.data || image.width <= 0 || image.height <= 0 || image.stride < image.width) {
    return Status::Error("tags: empty or malformed image (" + std::to_string(image.width) + "x" +
                         std::to_string(image.height) + ", stride " + std::to_string(image.stride) +
                         ")");
  }
  if (image.width >= 32768 || image.height >= 32768) {
    return Status::Error("tags: image larger than libapriltag's 32767 px limit");
  }
  // libapriltag reads the buffer only; its struct is not const-qualified.
  image_u8_t im{image.width, image.height, image.stride, const_cast<uint8_t*>(image.data)};
  zarray_t* dets = apriltag_detector_detect(detector_, &im);
  if (!dets) return Status::Error("tags: libapriltag returned no result");
  for (int i = 0; i < zarray_size(dets); ++i) {
    apriltag_detection_t* det = nullptr;
    zarray_get(dets, i, &det);
    TagDetection t;
    t.id = det->id;
    t.hamming = det->hamming;
    t.decision_margin = det->decision_margin;
    for (int k = 0; k < 4; ++k) t.corners[k] = Eigen::Vector2d(det->p[k][0], det->p[k][1]);
    t.center = Eigen::Vector2d(det->c[0], det->c[1]);
    t.area = QuadArea(t.corners);
    if (t.area < config_.min_area || t.decision_margin < config_.min_decision_margin) continue;
    out->push_back(t);
  }
  apriltag_detections_destroy(dets);
  std::sort(out->begin(), out->end(), [](const TagDetection& a, const TagDetection& b) {
    if (a.id != b.id) return a.id < b.id;
    for (int k = 0; k < 4; ++k) {
      for (int c = 0; c < 2; ++c) {
        if (std::abs(a.corners[k][c] - b.corners[k][c]) > 0.1) {
          return a.corners[k][c] < b.corners[k][c];
        }
      }
    }
    return false;
  });
  return Status::Ok();
}

}  // namespace tunnelsam

// Tag commands (issue 7):
// `tunnelsam detect-tags <image>...`: AprilTag detections of images (libapriltag through
// frontends/tags, settings from the config's `tag_detector` section) as JSON on stdout;
// a missing or undecodable image is an error naming the file (the others are still
// reported).
// `tunnelsam tags` and `tags compare`: apps/cmd_tagslam.cc.
#include <spdlog/spdlog.h>

#include <iostream>
#include <nlohmann/json.hpp>

#include "apps/cmd_tagslam.h"
#include "apps/commands.h"
#include "apps/config_yaml.h"
#include "core/io/image.h"
#include "frontends/tags/tag_detector.h"

namespace tunnelsam::app {
namespace {

struct DetectTagsOptions {
  std::vector<std::string> images;
};

int RunDetectTags(const DetectTagsOptions& o, const Config& cfg) {
  std::unique_ptr<TagDetector> det;
  if (Status st = TagDetector::Create(cfg.tag_detector, &det); !st.ok()) {
    spdlog::error("{}", st.message());
    return 2;
  }
  nlohmann::json out = nlohmann::json::array();
  int failed = 0;
  for (const std::string& path : o.images) {
    GrayImage img;
    std::vector<TagDetection> tags;
    Status st = ReadGrayImage(path, &img);
    if (st.ok()) st = det->Detect({img.width, img.height, img.width, img.data.data()}, &tags);
    if (!st.ok()) {
      const std::string& m = st.message();
      spdlog::error("{}", m.find(path) != std::string::npos ? m : path + ": " + m);
      ++failed;
      continue;
    }
    nlohmann::json j = {{"image", path}, {"width", img.width}, {"height", img.height}};
    j["detections"] = nlohmann::json::array();
    for (const TagDetection& t : tags) {
      nlohmann::json c = nlohmann::json::array();
      for (const Eigen::Vector2d& p : t.corners) c.push_back({p.x(), p.y()});
      j["detections"].push_back({{"id", t.id},
                                 {"hamming", t.hamming},
                                 {"decision_margin", t.decision_margin},
                                 {"area_px", t.area},
                                 {"center", {t.center.x(), t.center.y()}},
                                 {"corners", c}});
    }
    spdlog::info("{}: {} tags", path, tags.size());
    out.push_back(j);
  }
  std::cout << out.dump(2) << std::endl;
  return failed ? 2 : 0;
}

}  // namespace

void RegisterTags(CLI::App& app, GlobalOptions& g) {
  auto o = std::make_shared<DetectTagsOptions>();
  CLI::App* c = app.add_subcommand(
      "detect-tags", "AprilTag detections of images (JSON; settings: config section tag_detector)");
  c->add_option("images", o->images, "image files (any format OpenCV reads)")->required();
  c->callback([o, &g] { g.exit_code = RunDetectTags(*o, g.config); });
  RegisterTagSlam(
      app, g.config.tagslam, [&g] { return ConfigToYaml(g.config); }, &g.exit_code);
}

}  // namespace tunnelsam::app

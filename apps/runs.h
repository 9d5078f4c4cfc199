// Runs one command's job for another (the chapter-8 `benchmark` runs the lidar window and
// batch and a tag SLAM of the same flight).
#pragma once

#include <string>

#include "apps/app_config.h"

namespace tunnelsam::app {

struct OdometryOptions {
  std::string dataset, out;
  bool realtime = false;
  double max_duration = 0;  // process only this much of the flight [s] (0: all)
  std::string tag_map;      // a surveyed tag map (poses.yaml form) to localise against
};
// `tunnelsam odometry` (batch false) or `tunnelsam batch`: the exit code.
int RunOdometry(const OdometryOptions& o, const Config& cfg, bool batch);

// `tunnelsam tags`' outputs: WriteTagsOutputs in apps/cmd_tagslam.h.

}  // namespace tunnelsam::app

// `tunnelsam tags` and `tunnelsam tags compare` (TagSLAM-compatible tag SLAM), registered by
// both binaries: `tunnelsam` (apps/main.cc: no PCL, no image codecs) and tunnelsam-full
// (apps/main_full.cc).
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <string>

#include "core/common/status.h"
#include "core/io/tagslam_io.h"
#include "solvers/tag_slam.h"

namespace tunnelsam::app {

// Adds `tags` (and its `compare`). `cfg` is read when a command runs (after the config file
// is loaded); `config_yaml` gives the effective configuration written to the output folder.
void RegisterTagSlam(CLI::App& app, const TagSlamConfig& cfg,
                     std::function<std::string()> config_yaml, int* exit_code);

// poses.yaml, camera_poses.yaml, trajectory_<body>.tum, solution.csv, tag_corners.txt,
// summary.json and config.yaml (`config_yaml`) of a solved case in `out`. wall_s: the whole
// run; load_s: the part of it that read the inputs (time_s.processing is the rest).
Status WriteTagsOutputs(const std::string& out, const TagSlamInputs& in, const TagSlam& slam,
                        const TagSlamReport& rep, const std::string& config_yaml, double wall_s,
                        double load_s = 0);

}  // namespace tunnelsam::app

// `tunnelsam benchmark` (thesis ch. 8) on a short simulated flight along tag lines on both
// walls, rendered at 640 x 512: the tag estimate, the lidar window and batch, their
// differences in the tag-centreline frames and their errors against the ground truth.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "tests/apps/run_cli.h"
#include "tests/test_util.h"

namespace {

using tunnelsam::test::RunCli;
using tunnelsam::test::RunResult;

nlohmann::json ReadJson(const std::string& path) {
  std::ifstream f(path);
  return nlohmann::json::parse(f);
}

TEST(Benchmark, TagsAgainstLidarOnASimulatedFlight) {
  namespace fs = std::filesystem;
  const std::string top = tunnelsam::test::TempDir("benchmark");
  const std::string ds = top + "/flight";
  {
    std::ofstream(top + "/sim.yaml")
        << "sim:\n  scene:\n    tag_line_theta_deg: 30\n    tag_line_mirror: true\n"
           "  flight:\n    reach_gate: false\n    start_s: 9\n    hover_time: 1\n"
           "    climb_time: 2\n";
  }
  RunResult r = RunCli("--config " + top +
                       "/sim.yaml simulate --preset center-hill --duration 12 --camera-scale 0.5 "
                       "--camera-rate 2 --out " +
                       ds);
  ASSERT_EQ(r.code, 0) << r.out;
  r = RunCli("benchmark " + ds + " --out " + top + "/bench");
  ASSERT_EQ(r.code, 0) << r.out;
  const std::string b = top + "/bench";
  for (const char* f :
       {"report.md", "summary.json", "local_tag_centreline.csv", "local_own_map.csv",
        "centreline.csv", "tag_radii.csv", "reprojection.csv", "adjacent_tags.csv", "tag_plane.csv",
        "tagslam/poses.yaml", "tagslam/trajectory_rig.tum", "lidar/trajectory.tum",
        "lidar/window/trajectory.tum", "local_tag_centreline.png", "map_quality.png",
        "centreline.png"}) {
    EXPECT_TRUE(fs::exists(b + "/" + f)) << f;
  }
  const nlohmann::json j = ReadJson(b + "/summary.json");
  const auto& t = j["vs_truth"]["tags"];
  const auto& batch = j["vs_truth"]["batch"];
  const auto& q = j["map_quality"];
  const auto& c = j["centreline_vs_truth"];
  std::printf(
      "tags: %d frames; cross-section RMSE %.2f / %.2f cm, axial %.2f cm, roll/pitch/yaw %.2f / "
      "%.2f / %.2f deg; batch cross-section %.2f / %.2f cm; reprojection %.3f px; adjacent "
      "error max %.1f mm; tag-to-plane max %.1f mm; centreline RMS %.1f mm, max %.1f mm\n",
      t["matched"].get<int>(), 100 * t["lateral_rmse_m"].get<double>(),
      100 * t["vertical_rmse_m"].get<double>(), 100 * t["axial_rmse_m"].get<double>(),
      t["roll_rmse_deg"].get<double>(), t["pitch_rmse_deg"].get<double>(),
      t["yaw_rmse_deg"].get<double>(), 100 * batch["lateral_rmse_m"].get<double>(),
      100 * batch["vertical_rmse_m"].get<double>(), q["reprojection_mean_px"].get<double>(),
      1e3 * q["adjacent_distance_error_m"]["max"].get<double>(),
      1e3 * q["tag_to_plane_m"]["max"].get<double>(), 1e3 * c["distance_rms_m"].get<double>(),
      1e3 * c["distance_max_m"].get<double>());
  // The tag estimate is the reference of the thesis: centimetre-level against the truth.
  EXPECT_GE(t["matched"].get<int>(), 10);
  EXPECT_LT(t["lateral_rmse_m"].get<double>(), 0.02);
  EXPECT_LT(t["vertical_rmse_m"].get<double>(), 0.02);
  EXPECT_LT(t["axial_rmse_m"].get<double>(), 0.03);
  EXPECT_LT(t["yaw_rmse_deg"].get<double>(), 0.5);
  EXPECT_LT(t["roll_rmse_deg"].get<double>(), 0.5);
  // Issue 6's cross-section bound for the lidar batch.
  EXPECT_LT(batch["lateral_rmse_m"].get<double>(), 0.03);
  EXPECT_LT(batch["vertical_rmse_m"].get<double>(), 0.03);
  // Map quality: sub-pixel corners, the 1 m spacing and the level plane within a centimetre.
  EXPECT_LT(q["reprojection_mean_px"].get<double>(), 0.5);
  EXPECT_LT(q["adjacent_distance_error_m"]["max"].get<double>(), 0.01);
  EXPECT_LT(q["tag_to_plane_m"]["max"].get<double>(), 0.01);
  EXPECT_GE(q["tag_to_plane_m"]["n"].get<int>(), 6);
  EXPECT_LT(c["distance_rms_m"].get<double>(), 0.03);
  // Differences to the tag estimate exist for both lidar estimates in both frame families.
  for (const char* frame : {"tag_centreline", "own_map"}) {
    for (const char* e : {"window", "batch"}) {
      EXPECT_GE(j[frame]["vs_tags"][e]["n"].get<int>(), 5) << frame << " " << e;
      EXPECT_LT(j[frame]["vs_tags"][e]["lateral_rms_m"].get<double>(), 0.05) << frame << " " << e;
    }
  }
  // --reuse keeps the lidar run.
  const auto before = fs::last_write_time(b + "/lidar/trajectory.tum");
  r = RunCli("benchmark " + ds + " --out " + b + " --reuse --no-plots");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("reusing"), std::string::npos) << r.out;
  EXPECT_EQ(before, fs::last_write_time(b + "/lidar/trajectory.tum"));
  // Ctrl-C during the lidar run (paced at sensor time: 12 s) stops the benchmark (exit 130)
  // with that run's outputs.
  r = RunCli("benchmark " + ds + " --out " + top + "/interrupted --no-plots --realtime",
             "timeout --preserve-status -s INT 3 ");
  EXPECT_EQ(r.code, 130) << r.out;
  EXPECT_TRUE(fs::exists(top + "/interrupted/lidar/trajectory.tum"));
}

TEST(Benchmark, BadInputIsAnError) {
  const std::string top = tunnelsam::test::TempDir("benchmark_bad");
  RunResult r = RunCli("benchmark " + top + "/missing --out " + top + "/o");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("missing"), std::string::npos) << r.out;
  // A flight without cameras: named, no crash.
  { std::ofstream(top + "/sim.yaml") << "sim:\n  flight:\n    hover_time: 1\n    climb_time: 1\n"; }
  r = RunCli("--config " + top + "/sim.yaml simulate --preset center-hill --duration 10 " +
             "--cameras 0 --out " + top + "/nocam");
  ASSERT_EQ(r.code, 0) << r.out;
  r = RunCli("benchmark " + top + "/nocam --out " + top + "/o");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("no camera images"), std::string::npos) << r.out;
  // odometry --tag-map: a missing map file is an error naming it; a map without images to
  // use it is a warning.
  r = RunCli("odometry " + top + "/nocam --out " + top + "/o2 --tag-map " + top + "/none.yaml");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("none.yaml"), std::string::npos) << r.out;
  r = RunCli("odometry " + top + "/nocam --out " + top + "/o3 --tag-map " + top +
             "/nocam/groundtruth/tags.yaml");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("not used"), std::string::npos) << r.out;
}

}  // namespace

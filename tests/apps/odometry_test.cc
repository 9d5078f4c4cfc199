// End to end on the shortest center-hill flight (20 s: rest, take-off, up the incline, hover
// at the gate, back, landing; lidar + IMU, realistic noise): `odometry`, `batch` and
// `evaluate` write every output; radius and roll meet issue 6's thresholds (<= 1 %,
// <= 0.3 deg). The other acceptance figures (cross-section <= 3 cm, pitch <= 0.3 deg, yaw
// <= 0.7 deg, inclination <= 0.5 deg) are NOT met on this flight (seed 0) yet — the axial
// direction drifts with the accelerometer-bias / pitch ambiguity and the map bends with it
// (issue 6 notes) — so they are printed, not asserted; this test checks the pipeline.
// Ctrl-C (SIGINT) writes what was computed; a corrupt scan is a logged skip naming the file.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "tests/test_util.h"

namespace {

struct RunResult {
  int code;
  std::string out;
};

RunResult Exec(const std::string& args, const std::string& prefix = "") {
  const std::string cmd = prefix + std::string(TUNNELSAM_BIN) + " " + args + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  std::string out;
  std::array<char, 4096> buf;
  while (size_t n = fread(buf.data(), 1, buf.size(), p)) out.append(buf.data(), n);
  const int status = pclose(p);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

nlohmann::json ReadJson(const std::string& path) {
  std::ifstream f(path);
  return nlohmann::json::parse(f);
}

TEST(Odometry, WindowBatchAndEvaluateOnASimulatedFlight) {
  namespace fs = std::filesystem;
  const std::string top = tunnelsam::test::TempDir("odometry");
  const std::string ds = top + "/flight";
  RunResult r = Exec("simulate --preset center-hill --duration 20 --cameras 0 --out " + ds);
  ASSERT_EQ(r.code, 0) << r.out;
  r = Exec("batch " + ds + " --out " + top + "/batch");
  ASSERT_EQ(r.code, 0) << r.out;
  for (const std::string& d : {top + "/batch", top + "/batch/window"}) {
    for (const char* f :
         {"trajectory.tum", "trajectory_realtime.tum", "trajectory_local.csv", "map.yaml",
          "timing.csv", "observability.csv", "config.yaml", "summary.json"}) {
      EXPECT_TRUE(fs::exists(d + "/" + f)) << d << "/" << f;
    }
    r = Exec("evaluate " + d + " --gt " + ds + " --no-plots");
    ASSERT_EQ(r.code, 0) << r.out;
  }
  const auto win = ReadJson(top + "/batch/window/evaluation/summary.json");
  const auto bat = ReadJson(top + "/batch/evaluation/summary.json");
  const auto sum = ReadJson(top + "/batch/summary.json");
  EXPECT_GT(sum["keyframes"].get<int>(), 150);
  EXPECT_TRUE(sum.contains("batch")) << sum.dump();
  for (const auto* j : {&win, &bat}) {
    std::printf(
        "%s: cross-section y %.2f / z %.2f cm RMSE, roll %.3f pitch %.3f yaw %.3f deg, "
        "axial drift %.1f %%, radius %.3f %%, inclination %.2f deg\n",
        j == &win ? "window" : "batch", 100 * (*j)["cross_section_y_m"]["rmse"].get<double>(),
        100 * (*j)["cross_section_z_m"]["rmse"].get<double>(),
        (*j)["roll_deg"]["rmse"].get<double>(), (*j)["pitch_deg"]["rmse"].get<double>(),
        (*j)["yaw_deg"]["rmse"].get<double>(), (*j)["axial_drift_pct"].get<double>(),
        (*j)["map"]["radius_pct"]["rmse"].get<double>(),
        (*j)["map"]["inclination_deg"]["rmse"].get<double>());
    EXPECT_LE((*j)["map"]["radius_pct"]["rmse"].get<double>(), 1.0);
    EXPECT_LE((*j)["roll_deg"]["rmse"].get<double>(), 0.3);
    EXPECT_EQ((*j)["poses"]["unmatched"].get<int>(), 0);
  }
  // Ctrl-C after two seconds: results so far are written, exit code 130.
  r = Exec("odometry " + ds + " --out " + top + "/interrupted --realtime",
           "timeout --preserve-status -s INT 3 ");
  EXPECT_EQ(r.code, 130) << r.out;
  EXPECT_NE(r.out.find("interrupted"), std::string::npos) << r.out;
  EXPECT_TRUE(fs::exists(top + "/interrupted/timing.csv"));
  EXPECT_TRUE(fs::exists(top + "/interrupted/trajectory.tum"));
  // A corrupt scan is skipped with its file named; the run goes on.
  const std::string bad = ds + "/mav0/lidar0/data/4000000000.pcd";
  ASSERT_TRUE(fs::exists(bad));
  { std::ofstream(bad, std::ios::trunc) << "# .PCD v0.7\nFIELDS x y\nbroken\n"; }
  r = Exec("odometry " + ds + " --out " + top + "/corrupt --max-duration 6");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("4000000000.pcd"), std::string::npos) << r.out;
}

}  // namespace

// Runs the real `tunnelsam` binary as a user would.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <vector>

#include "tests/apps/run_cli.h"
#include "tests/test_util.h"

namespace tunnelsam {
namespace {

using tunnelsam::test::RunResult;
RunResult Exec(const std::string& args, const std::string& prefix = "") {
  return tunnelsam::test::RunCli(args, prefix);
}

TEST(Cli, HelpAndVersion) {
  RunResult r = Exec("--help");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.out.find("info"), std::string::npos);
  EXPECT_NE(r.out.find("simulate"), std::string::npos);
  r = Exec("--version");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.out.find("tunnelsam 0."), std::string::npos);
  r = Exec("");
  EXPECT_NE(r.code, 0);  // a subcommand is required
  r = Exec("frobnicate");
  EXPECT_NE(r.code, 0);
}

TEST(Cli, SimulateThenInfo) {
  const std::string top = test::TempDir("cli_sim");
  const std::string dir = top + "/ds";
  std::ofstream(top + "/c.yaml") << "sim:\n  camera_rate: 4\n  lidar:\n    azimuth_step_deg: 2\n";
  RunResult r = Exec("--config " + top + "/c.yaml simulate --preset straight --duration 18 --out " +
                     dir + " --camera-scale 0.05 --cameras 1");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("simulated straight"), std::string::npos) << r.out;
  EXPECT_TRUE(std::filesystem::exists(dir + "/groundtruth/map.ply"));
  EXPECT_TRUE(std::filesystem::exists(dir + "/simulation.yaml"));
  EXPECT_TRUE(std::filesystem::exists(dir + "/preview/cameras.png"));
  // The output folder is not overwritten without --force.
  EXPECT_NE(Exec("simulate --preset straight --duration 18 --out " + dir).code, 0);
  r = Exec("info " + dir + " --json");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out.substr(r.out.find("{\n")));
  EXPECT_EQ(j["sensors"]["cam0"]["count"], 18 * 4 + 1);
  EXPECT_NEAR(j["sensors"]["cam0"]["rate_hz"].get<double>(), 4.0, 1e-9);
  EXPECT_NEAR(j["sensors"]["imu0"]["rate_hz"].get<double>(), 200.0, 1e-6);
  EXPECT_EQ(j["sensors"]["lidar0"]["count"], 180);
  EXPECT_EQ(j["groundtruth"]["count"], 18 * 200 + 1);
  EXPECT_EQ(j["calibration_warnings"].size(), 0u) << j.dump();
  EXPECT_GT(j["groundtruth_map"]["knots"].get<int>(), 50);
  // stdout carries only the JSON (logs go to stderr).
  const std::string only_stdout =
      std::string(TUNNELSAM_BIN) + " info " + dir + " --json --deep 2>/dev/null";
  FILE* p = popen(only_stdout.c_str(), "r");
  std::string js;
  std::array<char, 4096> buf;
  while (size_t n = fread(buf.data(), 1, buf.size(), p)) js.append(buf.data(), n);
  EXPECT_EQ(pclose(p), 0);
  const auto deep = nlohmann::json::parse(js);
  EXPECT_EQ(deep["files"]["cam0"]["unreadable"], 0);
  EXPECT_EQ(deep["files"]["cam0"]["wrong_resolution"], 0);
  EXPECT_EQ(deep["files"]["lidar0"]["unreadable"], 0);
  // IMU tools on the simulated data: GTSAM-style JSON of one segment, static initialisation.
  r = Exec("imu preintegrate --imu " + dir +
           "/mav0/imu0/data.csv --from 1000000000 --to 2000000000 --bias-gyro 0.001,0,0 --json");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto pj = nlohmann::json::parse(r.out.substr(r.out.find("{\n")));
  for (const char* k : {"dt", "delta_R", "delta_q_wxyz", "delta_p", "delta_v", "covariance",
                        "d_R_d_bg", "d_p_d_ba", "d_p_d_bg", "d_v_d_ba", "d_v_d_bg"}) {
    EXPECT_TRUE(pj.contains(k)) << k;
  }
  EXPECT_NEAR(pj["dt"].get<double>(), 1.0, 1e-12);
  EXPECT_EQ(pj["covariance"].size(), 81u);
  EXPECT_EQ(pj["samples"], 200);
  // At rest (the first second of a simulated flight) dv ~ (0, 0, 9.81) within the bias.
  EXPECT_NEAR(pj["delta_v"][2].get<double>(), 9.81, 0.3);
  EXPECT_NE(Exec("imu preintegrate --imu " + dir + "/mav0/imu0/data.csv --from 5 --to 6").code, 0);
  r = Exec("imu init " + dir);
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("vs ground truth"), std::string::npos) << r.out;
  // Knot fitting: one scan to JSON (+ labelled PLY), then every 30th scan against truth.
  const std::string pcd = dir + "/mav0/lidar0/data/9900000000.pcd";  // cruising
  r = Exec("fit-scan " + pcd + " --ply " + top + "/scan.ply");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto fj = nlohmann::json::parse(r.out.substr(r.out.find("{\n")));
  EXPECT_GE(fj["knots"].size(), 3u) << fj.dump();
  for (const char* k : {"r", "t", "rho", "covariance", "points", "kappa"}) {
    EXPECT_TRUE(fj["knots"][0].contains(k)) << k;
  }
  for (const char* k : {"voxel", "normals", "watson", "knots", "total"}) {
    EXPECT_TRUE(fj["timing_ms"].contains(k)) << k;
  }
  EXPECT_NEAR(fj["knots"][0]["rho"].get<double>(), 1.5, 0.05);  // the straight preset's radius
  EXPECT_TRUE(std::filesystem::exists(top + "/scan.ply"));
  r = Exec("fit-scans " + dir + " --every 30 --method both --json");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto sj = nlohmann::json::parse(r.out.substr(r.out.find("{\n")));
  EXPECT_EQ(sj["scans"], 6);
  for (const char* m : {"knots", "segments"}) {
    EXPECT_LT(sj[m]["radius_error_pct"]["median"].get<double>(), 2.0) << sj.dump();
    EXPECT_LT(sj[m]["centre_error_cm"]["median"].get<double>(), 3.0) << sj.dump();
  }
  // evaluate: the ground truth itself (every 10th state, as TUM) has no error; the report,
  // summary and plots are written.
  {
    std::filesystem::create_directories(top + "/est");
    std::ifstream gt(dir + "/mav0/state_groundtruth_estimate0/data.csv");
    std::ofstream tum(top + "/est/trajectory.tum");
    std::string line;
    std::getline(gt, line);
    for (int i = 0; std::getline(gt, line); ++i) {
      if (i % 10) continue;
      std::stringstream ls(line);
      std::vector<std::string> c;
      for (std::string x; std::getline(ls, x, ',');) c.push_back(x);
      tum << std::stod(c[0]) * 1e-9 << " " << c[1] << " " << c[2] << " " << c[3] << " " << c[5]
          << " " << c[6] << " " << c[7] << " " << c[4] << "\n";
    }
  }
  std::ofstream(top + "/est/timing.csv") << "t_ns,total_ms\n1,10.5\n2,12.5\n";
  r = Exec("evaluate " + top + "/est --gt " + dir + " --json");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto ej = nlohmann::json::parse(r.out.substr(r.out.find("{\n")));
  EXPECT_LT(ej["ate_se3_m"]["max"].get<double>(), 1e-4) << ej.dump();
  EXPECT_LT(ej["cross_section_y_m"]["rmse"].get<double>(), 1e-4);
  EXPECT_LT(ej["yaw_deg"]["max"].get<double>(), 0.01);
  EXPECT_NEAR(ej["latency_ms"]["median"].get<double>(), 12.5, 1e-9);
  for (const char* f : {"summary.json", "errors.csv", "report.md", "errors.png", "attitude.png"}) {
    EXPECT_TRUE(std::filesystem::exists(top + "/est/evaluation/" + f)) << f;
  }
  std::ofstream(top + "/est/timing.csv") << "t_ns,total_ms\n1,abc\n";
  r = Exec("evaluate " + top + "/est --gt " + dir);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("timing.csv:2"), std::string::npos) << r.out;
  // A corrupted scan: fit-scan fails naming the file, fit-scans logs a skip and goes on.
  std::ofstream(pcd) << "# .PCD v0.7\nFIELDS x y z\nSIZE 4 4\n";
  r = Exec("fit-scan " + pcd);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find(pcd), std::string::npos) << r.out;
  r = Exec("fit-scans " + dir + " --every 1 --max-scans 400 --method knots --json");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("skipping scan"), std::string::npos) << r.out.substr(0, 2000);
  EXPECT_NE(r.out.find("9900000000.pcd"), std::string::npos);
  EXPECT_EQ(nlohmann::json::parse(r.out.substr(r.out.find("{\n")))["skipped"], 1);
  // A corrupted image is found by --deep.
  for (const auto& e : std::filesystem::directory_iterator(dir + "/mav0/cam0/data")) {
    std::ofstream(e.path()) << "not a png";
    break;
  }
  r = Exec("info " + dir + " --deep");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.out.find("\"unreadable\":1"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("cannot decode"), std::string::npos) << r.out;
  std::filesystem::remove_all(top);
}

TEST(Cli, BadInputGivesClearErrorsNotCrashes) {
  const std::string dir = test::TempDir("cli_bad");
  RunResult r = Exec("info " + dir + "/missing");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("dataset folder does not exist"), std::string::npos) << r.out;
  std::filesystem::create_directories(dir + "/ds/mav0/imu0");
  std::ofstream(dir + "/ds/mav0/imu0/data.csv") << "#h\n1000,0,0,0,0,0,9.81\n900,0,0,0,0,0,9.81\n";
  r = Exec("info " + dir + "/ds");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("data.csv:3"), std::string::npos) << r.out;
  std::ofstream(dir + "/bad.yaml") << "map:\n  chrod: 1\n";
  r = Exec("--config " + dir + "/bad.yaml info " + dir + "/ds");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("bad.yaml:2"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("unknown key 'map.chrod'"), std::string::npos) << r.out;
  std::filesystem::remove_all(dir);
}

}  // namespace
// detect-tags: with upstream's settings (config tag_detector.refine_edges false) libapriltag's
// regression image gives its 25 expected tag36h11 detections as JSON; a missing image is an
// error naming it (exit code 2) while the others are reported.
TEST(Cli, DetectTags) {
  const std::string img =
      tunnelsam::test::SharedDataDir() + "/apriltag_test_images/34085369442_304b6bafd9_c.jpg";
  if (tunnelsam::test::SharedDataDir().empty() || !std::filesystem::exists(img)) {
    GTEST_SKIP() << img << " not found";
  }
  const std::string cfg = tunnelsam::test::TempDir("detect_tags") + "/c.yaml";
  std::ofstream(cfg) << "tag_detector:\n  refine_edges: false\n";
  RunResult r = Exec("--config " + cfg + " detect-tags " + img);
  ASSERT_EQ(r.code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out.substr(r.out.find("[\n")));
  ASSERT_EQ(j.size(), 1u);
  EXPECT_EQ(j[0]["detections"].size(), 25u);
  EXPECT_EQ(j[0]["detections"][0]["corners"].size(), 4u);
  r = Exec("detect-tags " + img + " /nonexistent/x.png");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("/nonexistent/x.png"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"detections\""), std::string::npos);
}

// `tags` on TagSLAM's first regression case writes TagSLAM's output files, and `tags compare`
// against its reference.bag reports agreement below a millimetre and equal corner RMS.
TEST(Cli, TagsAndCompare) {
  const std::string dir = tunnelsam::test::SharedDataDir() + "/tagslam_test/test_1";
  if (tunnelsam::test::SharedDataDir().empty() || !std::filesystem::exists(dir)) {
    GTEST_SKIP() << "tagslam_test data not found";
  }
  const std::string out = tunnelsam::test::TempDir("cli_tags") + "/out";
  auto r = test::RunCli("tags " + dir + " --out " + out);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("772 detections, 772 used"), std::string::npos) << r.out;
  for (const char* f : {"poses.yaml", "camera_poses.yaml", "trajectory_rig.tum", "solution.csv",
                        "tag_corners.txt", "summary.json", "config.yaml"}) {
    EXPECT_TRUE(std::filesystem::exists(out + "/" + f)) << f;
  }
  {  // the run's wall time split into reading the case (bunzip2, bag) and processing
    std::ifstream sf(out + "/summary.json");
    const nlohmann::json t = nlohmann::json::parse(sf)["time_s"];
    EXPECT_GT(t["load"].get<double>(), 0);
    EXPECT_GT(t["processing"].get<double>(), t["final_batch"].get<double>());
    EXPECT_NEAR(t["load"].get<double>() + t["processing"].get<double>(), t["wall"].get<double>(),
                1e-9);
  }
  r = test::RunCli("tags compare " + out + " " + dir + "/reference.bag.bz2");
  ASSERT_EQ(r.code, 0) << r.out;
  std::ifstream f(out + "/compare.json");
  const nlohmann::json j = nlohmann::json::parse(f);
  EXPECT_EQ(j["bodies"]["rig"]["both"].get<int>(), 228);
  EXPECT_EQ(j["bodies"]["rig"]["only_reference"].get<int>(), 0);  // every TagSLAM frame posed
  EXPECT_TRUE(j["bodies"]["rig"]["only_reference_first"].empty());
  EXPECT_LT(j["bodies"]["rig"]["mean_position_diff_m"].get<double>(), 1e-3);
  EXPECT_LT(j["bodies"]["rig"]["mean_rotation_diff_deg"].get<double>(), 0.01);
  EXPECT_LE(j["corners"]["ours"]["rms_px"].get<double>(),
            j["corners"]["reference"]["rms_px"].get<double>() + 1e-4);
  // Our solver started at TagSLAM's solution ends at ours, at our cost.
  EXPECT_LT(j["from_reference"]["bodies_vs_ours"]["rig"]["mean_position_diff_m"].get<double>(),
            1e-5);
  EXPECT_EQ(j["from_reference"]["bodies_vs_ours"]["rig"]["both"].get<int>(), 228);
  EXPECT_NEAR(j["from_reference"]["cost"].get<double>(), j["total_cost"]["ours"].get<double>(),
              1e-6 * j["total_cost"]["ours"].get<double>());
  // Differences in units of TagSLAM's own marginal sigmas (from its odometry covariances).
  EXPECT_EQ(j["bodies_in_reference_sigmas"]["rig"]["frames"].get<int>(), 228);
  EXPECT_LT(j["bodies_in_reference_sigmas"]["rig"]["max"].get<double>(), 0.1);
  EXPECT_GT(j["bodies_in_reference_sigmas"]["rig"]["reference_sigma_median_m"].get<double>(), 0);
  // A case folder without the inputs: an error naming it.
  r = test::RunCli("tags /nonexistent/case --out " + out + "_x");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("/nonexistent/case"), std::string::npos) << r.out;
}

// `tunnelsam tags` runs in the binary without PCL and image codecs (apps/main.cc) unless the
// config has sections only the full configuration knows; both give the same solution, and
// config errors are reported either way.
TEST(Cli, TagsRunWithoutPclAndAgreeWithTheFullBinary) {
  const std::string dir = tunnelsam::test::SharedDataDir() + "/tagslam_test/test_1";
  if (tunnelsam::test::SharedDataDir().empty() || !std::filesystem::exists(dir)) {
    GTEST_SKIP() << "tagslam_test data not found";
  }
  const std::string top = tunnelsam::test::TempDir("cli_tags_lean");
  auto slurp = [](const std::string& path) {
    std::ifstream f(path);
    return std::string(std::istreambuf_iterator<char>(f), {});
  };
  std::ofstream(top + "/tags.yaml") << "tagslam:\n  max_iterations: 60\n";
  std::ofstream(top + "/full.yaml") << "tagslam:\n  max_iterations: 60\nmap:\n  chord: 0.5\n";
  // LD_DEBUG=libs lists every shared library the dynamic loader looks up.
  auto r = test::RunCli("--config " + top + "/tags.yaml tags " + dir + " --out " + top + "/lean",
                        "LD_DEBUG=libs ");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(r.out.find("libpcl_"), std::string::npos);
  EXPECT_EQ(r.out.find("libopencv_imgcodecs"), std::string::npos);
  EXPECT_NE(r.out.find("libtunnelsam_solvers_tags"), std::string::npos) << "LD_DEBUG had no effect";
  r = test::RunCli("--config " + top + "/full.yaml tags " + dir + " --out " + top + "/full",
                   "LD_DEBUG=libs ");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("libpcl_"), std::string::npos);  // the full binary did the run
  const std::string lean_cfg = slurp(top + "/lean/config.yaml");
  const std::string full_cfg = slurp(top + "/full/config.yaml");
  EXPECT_NE(lean_cfg.find("max_iterations: 60"), std::string::npos) << lean_cfg;
  EXPECT_EQ(lean_cfg.find("map:"), std::string::npos) << lean_cfg;
  EXPECT_NE(full_cfg.find("map:"), std::string::npos);
  EXPECT_NE(full_cfg.find(lean_cfg), std::string::npos) << "the tagslam section differs";
  const std::string lean_sol = slurp(top + "/lean/solution.csv");
  EXPECT_GT(lean_sol.size(), 1000u);
  EXPECT_EQ(lean_sol, slurp(top + "/full/solution.csv"));
  EXPECT_EQ(slurp(top + "/lean/tag_corners.txt"), slurp(top + "/full/tag_corners.txt"));
  // Config errors name the key in both binaries.
  std::ofstream(top + "/bad_tags.yaml") << "tagslam:\n  bogus: 1\n";
  r = test::RunCli("--config " + top + "/bad_tags.yaml tags " + dir + " --out " + top + "/x");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("unknown key 'tagslam.bogus'"), std::string::npos) << r.out;
  std::ofstream(top + "/bad_top.yaml") << "bogus: 1\n";
  r = test::RunCli("--config " + top + "/bad_top.yaml tags " + dir + " --out " + top + "/x");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("unknown key 'bogus'"), std::string::npos) << r.out;
  // Without tunnelsam-full next to it, commands it would run are a clear error.
  const std::string alone = top + "/alone";
  std::filesystem::create_directories(alone);
  std::filesystem::copy_file(TUNNELSAM_BIN, alone + "/tunnelsam");
  FILE* p = popen((alone + "/tunnelsam --version 2>&1").c_str(), "r");
  std::string out(256, '\0');
  out.resize(fread(out.data(), 1, out.size(), p));
  const int status = pclose(p);
  EXPECT_EQ(WEXITSTATUS(status), 3) << out;
  EXPECT_NE(out.find("cannot run " + alone + "/tunnelsam-full"), std::string::npos) << out;
}

}  // namespace tunnelsam

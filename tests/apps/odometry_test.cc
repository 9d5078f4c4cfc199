// End to end on the shortest center-hill flight (20 s, seed 1: rest, take-off, up the
// incline, hover and turn at the gate, back, landing, rest; lidar + IMU, realistic noise):
// `odometry`, `batch` and `evaluate` write every output, and the issue-6 acceptance
// thresholds this flight meets are asserted:
// - batch: cross-section <= 3 cm (against the true map after 4-DoF alignment and against
//   its own map), roll/pitch <= 0.3 deg, yaw <= 0.7 deg, radius <= 1 %, inclination <= 0.5;
// - window: cross-section <= 3 cm, roll <= 0.3 deg, radius <= 1 %;
// - the axial error does not jump between consecutive keyframes (<= 3 cm);
// - zero-velocity updates at the rest before take-off, and none while the robot moves.
// - the axial position (world frame, from the first pose; evaluate's axial_world) within 3
//   reported sigmas on >= 90 % of the poses and within 7 cm RMSE (window 2.4 / batch 3.0 cm,
//   NEES 0.6 / 1.5 with 7 iterations per update and compressed walls, 2026-12-25; window 5.9 /
//   batch 4.3 cm, NEES 1.6 / 2.2 since the lidar gives no false axial information in straight
//   stretches, FactorsConfig::cylinder_degenerate_sigma; the window 3.4 cm, NEES 0.7 before;
//   over 6 seeds of this flight 5.0 -> 5.2 cm mean, own-map axial NEES 26.7 -> 2.4; 12 / 8 cm
//   and NEES 7 / 8 before the midpoint integration).
// NOT met, only printed (issue 6 notes): the same on the 60 s flight (bench/), the own-map
// arc-length NEES (it also moves with the map's parametrisation), the window within 20 % of
// the batch on cross-section.
// Ctrl-C (SIGINT) writes what was computed; a corrupt scan is a logged skip naming the file.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "tests/apps/run_cli.h"
#include "tests/test_util.h"

namespace {

using tunnelsam::test::RunResult;
RunResult Exec(const std::string& args, const std::string& prefix = "") {
  return tunnelsam::test::RunCli(args, prefix);
}

// The fields of one line of our CSV outputs (no quoting needed: their writers replace commas in
// text fields).
std::vector<std::string> Fields(const std::string& line) {
  std::vector<std::string> f;
  std::stringstream in(line);
  for (std::string x; std::getline(in, x, ',');) f.push_back(x);
  return f;
}

// The index of `name` among a CSV header line's fields (-1: none).
int Column(const std::string& header, const std::string& name) {
  const std::vector<std::string> f = Fields(header);
  const auto it = std::find(f.begin(), f.end(), name);
  return it == f.end() ? -1 : static_cast<int>(it - f.begin());
}

// A dataset CSV's lines (comments included), and the same written back without the rows
// stamped (first field [ns]) inside (from, to); returns how many were left out.
std::vector<std::string> ReadLines(const std::string& path) {
  std::vector<std::string> lines;
  std::ifstream in(path);
  for (std::string l; std::getline(in, l);) lines.push_back(l);
  return lines;
}
size_t WriteWithout(const std::string& path, const std::vector<std::string>& lines, long long from,
                    long long to) {
  size_t removed = 0;
  std::ofstream out(path);
  for (const std::string& l : lines) {
    const long long t = l.empty() || l[0] == '#' ? -1 : std::atoll(l.c_str());
    if (t > from && t < to) {
      ++removed;
      continue;
    }
    out << l << "\n";
  }
  return removed;
}

// The poses of a TUM trajectory after t0 [s].
int PosesAfter(const std::string& tum, double t0) {
  std::ifstream in(tum);
  int n = 0;
  for (std::string l; std::getline(in, l);) {
    n += !l.empty() && l[0] != '#' && std::atof(l.c_str()) > t0;
  }
  return n;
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
    for (const char* f : {"errors.csv", "own_map_errors.csv", "map_errors.csv"}) {
      EXPECT_TRUE(fs::exists(d + "/evaluation/" + f)) << d << " " << f;
    }
  }
  const auto win = ReadJson(top + "/batch/window/evaluation/summary.json");
  const auto bat = ReadJson(top + "/batch/evaluation/summary.json");
  const auto sum = ReadJson(top + "/batch/summary.json");
  EXPECT_GT(sum["keyframes"].get<int>(), 150);
  EXPECT_TRUE(sum.contains("batch")) << sum.dump();
  for (const auto* j : {&win, &bat}) {
    const bool is_batch = j == &bat;
    const auto& own = (*j)["own_map"];
    std::printf(
        "%s: cross-section y %.2f / z %.2f cm RMSE (own map %.2f / %.2f), roll %.3f pitch %.3f "
        "yaw %.3f deg, axial drift %.1f %%, radius %.3f %%, inclination %.2f deg, axial NEES "
        "%.1f (%.0f %% within 3 sigma), world axial %.1f cm RMSE, NEES %.1f\n",
        is_batch ? "batch" : "window", 100 * (*j)["cross_section_y_m"]["rmse"].get<double>(),
        100 * (*j)["cross_section_z_m"]["rmse"].get<double>(),
        100 * own["cross_section_y_m"]["rmse"].get<double>(),
        100 * own["cross_section_z_m"]["rmse"].get<double>(),
        (*j)["roll_deg"]["rmse"].get<double>(), (*j)["pitch_deg"]["rmse"].get<double>(),
        (*j)["yaw_deg"]["rmse"].get<double>(), (*j)["axial_drift_pct"].get<double>(),
        (*j)["map"]["radius_pct"]["rmse"].get<double>(),
        (*j)["map"]["inclination_deg"]["rmse"].get<double>(), own["axial_nees"].get<double>(),
        100 * own["axial_within_3sigma"].get<double>(),
        100 * (*j)["axial_world"]["error_m"]["rmse"].get<double>(),
        (*j)["axial_world"]["nees"].get<double>());
    EXPECT_EQ((*j)["poses"]["unmatched"].get<int>(), 0);
    EXPECT_GE((*j)["axial_world"]["within_3sigma"].get<double>(), 0.9);
    EXPECT_LE((*j)["axial_world"]["error_m"]["rmse"].get<double>(), 0.07);
    EXPECT_LE((*j)["map"]["radius_pct"]["rmse"].get<double>(), 1.0);
    EXPECT_LE((*j)["roll_deg"]["rmse"].get<double>(), 0.3);
    for (const char* k : {"cross_section_y_m", "cross_section_z_m"}) {
      EXPECT_LE(own[k]["rmse"].get<double>(), 0.03) << k;
      EXPECT_LE((*j)[k]["rmse"].get<double>(), 0.03) << k;
    }
    // The gate (an end wall): found once, and where it is in view the estimated distance to it
    // is the true one (batch 0.8 cm RMSE, window 4.7 cm measured).
    ASSERT_TRUE(j->contains("walls")) << j->dump();
    EXPECT_EQ((*j)["walls"]["walls"].get<int>(), 1);
    EXPECT_GT((*j)["walls"]["keyframes_with_wall"].get<int>(), 30);
    EXPECT_LE((*j)["walls"]["distance_error_m"]["rmse"].get<double>(), is_batch ? 0.02 : 0.07);
    // In real time (timing.csv's wall_distance: each keyframe right after its own solve,
    // against the wall as estimated then; 0.7 cm RMSE measured): what a robot approaching the
    // gate would use.
    ASSERT_TRUE((*j)["walls"].contains("realtime_distance_error_m")) << j->dump();
    EXPECT_LE((*j)["walls"]["realtime_distance_error_m"]["rmse"].get<double>(), 0.02);
    EXPECT_LE((*j)["walls"]["realtime_distance_error_m"]["max"].get<double>(), 0.05);
    // Issue 6's attitude and map thresholds, for the window too since its bend-change
    // factors (window 0.09 / 0.05 deg, inclination 0.30 deg measured; 0.56 deg before).
    EXPECT_LE((*j)["pitch_deg"]["rmse"].get<double>(), 0.3);
    EXPECT_LE((*j)["yaw_deg"]["rmse"].get<double>(), 0.7);
    EXPECT_LE((*j)["map"]["inclination_deg"]["rmse"].get<double>(), 0.5);
  }
  // Observability: the axial direction follows the IMU, it does not jump — between
  // consecutive keyframes (0.1 s apart) the axial error changes by at most 3 cm.
  for (const std::string& d : {top + "/batch", top + "/batch/window"}) {
    std::ifstream e(d + "/evaluation/errors.csv");
    std::string line;
    std::getline(e, line);
    double prev_t = -1, prev_ax = 0, worst = 0;
    int pairs = 0;
    while (std::getline(e, line)) {
      double t = 0, dist = 0, s_true = 0, ax = 0;
      ASSERT_EQ(std::sscanf(line.c_str(), "%lf,%lf,%lf,%lf", &t, &dist, &s_true, &ax), 4) << line;
      if (prev_t >= 0 && t - prev_t < 0.15) {
        worst = std::max(worst, std::abs(ax - prev_ax));
        ++pairs;
      }
      prev_t = t;
      prev_ax = ax;
    }
    EXPECT_GT(pairs, 100) << d;
    EXPECT_LE(worst, 0.03) << d;
    std::printf("%s: largest axial step between consecutive keyframes %.1f cm\n", d.c_str(),
                100 * worst);
  }
  // Zero-velocity updates: the 2 s rest before take-off (from initialisation on).
  {
    std::ifstream t(top + "/batch/window/timing.csv");
    std::string line;
    std::getline(t, line);
    const int k = Column(line, "still");
    ASSERT_GE(k, 0) << line;
    // The true speed at each keyframe time (nearest ground-truth sample, 200 Hz).
    std::vector<std::pair<int64_t, double>> speed;
    {
      std::ifstream g(ds + "/mav0/state_groundtruth_estimate0/data.csv");
      std::string row;
      std::getline(g, row);
      while (std::getline(g, row)) {
        std::array<double, 11> c{};
        long long t_ns = 0;
        if (std::sscanf(row.c_str(), "%lld,%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf", &t_ns, &c[0],
                        &c[1], &c[2], &c[3], &c[4], &c[5], &c[6], &c[7], &c[8], &c[9]) == 11) {
          speed.emplace_back(t_ns, std::sqrt(c[7] * c[7] + c[8] * c[8] + c[9] * c[9]));
        }
      }
    }
    ASSERT_GT(speed.size(), 1000u);
    int still = 0;
    double fastest_still = 0;
    while (std::getline(t, line)) {
      const std::vector<std::string> c = Fields(line);
      if (static_cast<int>(c.size()) <= k || c[k] != "1") continue;
      ++still;
      const int64_t t_ns = std::stoll(c[0]);
      auto it = std::lower_bound(speed.begin(), speed.end(), std::make_pair(t_ns, -1.0));
      ASSERT_NE(it, speed.end());
      fastest_still = std::max(fastest_still, it->second);
    }
    EXPECT_GE(still, 8);
    // A drone cruising at constant velocity is as still to the IMU as one at rest; a zero-
    // velocity update then pins a moving robot (the 60 s flights had them at 0.9 m/s).
    EXPECT_LT(fastest_still, 0.3);
    std::printf("zero-velocity keyframes: %d, fastest true speed among them %.3f m/s\n", still,
                fastest_still);
  }
  // `odometry` with a config, evaluated: its evaluation summary.
  auto run_with = [&](const std::string& name, const std::string& yaml) {
    std::ofstream(top + "/" + name + ".yaml") << yaml;
    RunResult o = Exec("--config " + top + "/" + name + ".yaml odometry " + ds + " --out " + top +
                       "/" + name);
    EXPECT_EQ(o.code, 0) << o.out;
    o = Exec("evaluate " + top + "/" + name + " --gt " + ds + " --no-plots");
    EXPECT_EQ(o.code, 0) << o.out;
    return ReadJson(top + "/" + name + "/evaluation/summary.json");
  };
  // The options of a 0.5 m map (off by default; measured in docs/ESTIMATOR.md): knot fits at
  // 1 m (+-0.5 m slabs) re-sampled into the 0.5 m map, and older keyframes keeping their point
  // associations while nothing moved by 1 cm: the same thresholds as the defaults, and the
  // map at its own spacing.
  {
    const auto fast = run_with("fast",
                               "map:\n  chord: 0.5\nwindow:\n  fit_chord: 1.0\n  "
                               "reassociate_tolerance: 0.01\nknots:\n  slab: 0.5\n");
    const auto& own = fast["own_map"];
    std::printf(
        "latency options: own map %.2f / %.2f cm, roll %.3f deg, inclination %.2f deg, arc "
        "length %.1f cm\n",
        100 * own["cross_section_y_m"]["rmse"].get<double>(),
        100 * own["cross_section_z_m"]["rmse"].get<double>(),
        fast["roll_deg"]["rmse"].get<double>(),
        fast["map"]["inclination_deg"]["rmse"].get<double>(),
        100 * own["axial_travelled_m"]["rmse"].get<double>());
    for (const char* k : {"cross_section_y_m", "cross_section_z_m"}) {
      EXPECT_LE(own[k]["rmse"].get<double>(), 0.03) << k;
      EXPECT_LE(fast[k]["rmse"].get<double>(), 0.03) << k;
    }
    EXPECT_LE(fast["roll_deg"]["rmse"].get<double>(), 0.3);
    EXPECT_LE(fast["pitch_deg"]["rmse"].get<double>(), 0.3);
    EXPECT_LE(fast["map"]["radius_pct"]["rmse"].get<double>(), 1.0);
    EXPECT_LE(fast["map"]["inclination_deg"]["rmse"].get<double>(), 0.5);
    EXPECT_LE(own["axial_travelled_m"]["rmse"].get<double>(), 0.3);
    std::ifstream m(top + "/fast/map.yaml");
    std::string line;
    std::vector<double> s;
    while (std::getline(m, line)) {
      double v = 0;
      if (std::sscanf(line.c_str(), "  - s: %lf", &v) == 1) s.push_back(v);
    }
    ASSERT_GT(s.size(), 20u);
    for (size_t i = 1; i < s.size(); ++i) EXPECT_NEAR(s[i] - s[i - 1], 0.5, 0.05) << i;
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

// A tunnel that is not circular (the rectangular corridor preset): the scans that show it are
// logged skips and the run ends with an error saying the model does not hold (exit code 3),
// its outputs written — not a silent wrong answer.
TEST(Odometry, NonCircularTunnelIsAnErrorNotAnEstimate) {
  namespace fs = std::filesystem;
  const std::string top = tunnelsam::test::TempDir("odometry_corridor");
  const std::string ds = top + "/flight";
  RunResult r = Exec("simulate --preset corridor --duration 17 --cameras 0 --out " + ds);
  ASSERT_EQ(r.code, 0) << r.out;
  r = Exec("odometry " + ds + " --out " + top + "/est --max-duration 8");
  EXPECT_EQ(r.code, 3) << r.out;
  EXPECT_NE(r.out.find("not circular"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("cylinder model does not hold"), std::string::npos) << r.out;
  EXPECT_TRUE(fs::exists(top + "/est/summary.json"));
  const auto sum = ReadJson(top + "/est/summary.json");
  EXPECT_GT(sum["not_circular_scans"].get<int>(), 10) << sum.dump();
}

// IMU dropouts in flight on the 17 s flight (samples removed from the CSV), bridged by default
// up to imu.bridge_max_gap (0.6 s): the odometry runs through them and logs the bridge. One of
// 0.2 s in fast flight (6.0-6.2 s, ~3 m/s): its cross-section error stays within issue 6's 3 cm
// (measured 1.75 / 0.61 cm RMSE). One of 0.5 s at the end of hard braking (8.0-8.5 s, 1.8 rad/s
// of pitch rate when it starts, 8 deg of turn over the gap): within 3 cm of the estimate's own
// map (measured 0.71 / 2.52 cm; in the world frame 2.15 / 3.62, the axial error tilting it).
// Until 2026-12-25 the last sample was held over the gap: 1.45 / 2.55 cm for the first, and the
// second turned the body 50 deg and diverged (own map 44.6 / 47.2 cm). One of 1.0 s is longer
// than the bridge: with window.restart off the scans after it are logged skips naming the gap
// (the preintegration from the last keyframe before it always crosses it) and the run ends
// normally with what came before; with it (the default) the next scan is re-localised on the
// map and the window goes on. A spike that throws the estimate out of the tunnel ends the run
// (below).
TEST(Odometry, ImuDropoutsAreBridgedUpTo06SecondsThenRestartTheWindow) {
  const std::string top = tunnelsam::test::TempDir("odometry_dropout");
  const std::string ds = top + "/flight";
  RunResult r = Exec("simulate --preset center-hill --duration 17 --cameras 0 --out " + ds);
  ASSERT_EQ(r.code, 0) << r.out;
  const std::string csv = ds + "/mav0/imu0/data.csv";
  const std::vector<std::string> lines = ReadLines(csv);
  auto drop = [&](long long from, long long to) { return WriteWithout(csv, lines, from, to); };
  // World-frame and own-map cross-section RMSE (y, z).
  auto cross_section = [&](const std::string& out) {
    RunResult e = Exec("evaluate " + out + " --gt " + ds + " --no-plots");
    EXPECT_EQ(e.code, 0) << e.out;
    const auto ev = ReadJson(out + "/evaluation/summary.json");
    const auto& own = ev["own_map"];
    return std::array<double, 4>{ev["cross_section_y_m"]["rmse"].get<double>(),
                                 ev["cross_section_z_m"]["rmse"].get<double>(),
                                 own["cross_section_y_m"]["rmse"].get<double>(),
                                 own["cross_section_z_m"]["rmse"].get<double>()};
  };

  ASSERT_GT(drop(6'000'000'000LL, 6'200'000'000LL), 35u);  // 200 Hz
  r = Exec("odometry " + ds + " --out " + top + "/short --max-duration 12");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("bridges"), std::string::npos) << r.out;
  EXPECT_GE(PosesAfter(top + "/short/trajectory.tum", 6.2), 50);  // 58 scans to 12 s
  const auto cs = cross_section(top + "/short");
  std::printf("0.2 s dropout bridged: cross-section y / z %.2f / %.2f cm RMSE\n", 100 * cs[0],
              100 * cs[1]);
  EXPECT_LE(cs[0], 0.03);
  EXPECT_LE(cs[1], 0.03);

  ASSERT_GT(drop(8'000'000'000LL, 8'500'000'000LL), 90u);
  r = Exec("odometry " + ds + " --out " + top + "/bridged --max-duration 12");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("bridges"), std::string::npos) << r.out;
  const int after = PosesAfter(top + "/bridged/trajectory.tum", 8.5);
  EXPECT_GE(after, 30) << r.out;  // 35 scans from 8.5 to 12 s
  const auto cb = cross_section(top + "/bridged");
  std::printf(
      "0.5 s dropout bridged: %d poses after it; cross-section y / z %.2f / %.2f cm RMSE, "
      "own map %.2f / %.2f\n",
      after, 100 * cb[0], 100 * cb[1], 100 * cb[2], 100 * cb[3]);
  EXPECT_LE(cb[2], 0.03);
  EXPECT_LE(cb[3], 0.03);

  // 1.0 s, longer than the bridge: without window.restart the odometry ends there; with it
  // (the default) the first scan after the dropout is re-localised on the map and the window
  // goes on from it, linked to the keyframe before the dropout by the bias random walk.
  ASSERT_GT(drop(8'000'000'000LL, 9'000'000'000LL), 190u);
  {
    std::ofstream cfg(top + "/no_restart.yaml");
    cfg << "window:\n  restart: false\n";
  }
  r = Exec("--config " + top + "/no_restart.yaml odometry " + ds + " --out " + top +
           "/ends --max-duration 12");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("exceeds max_gap"), std::string::npos) << r.out;
  EXPECT_GT(PosesAfter(top + "/ends/trajectory.tum", 6.0), 5);  // until the dropout
  EXPECT_EQ(PosesAfter(top + "/ends/trajectory.tum", 9.0), 0);
  EXPECT_EQ(ReadJson(top + "/ends/summary.json")["restarts"].size(), 0u);

  r = Exec("odometry " + ds + " --out " + top + "/restart --max-duration 12");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("re-localised"), std::string::npos) << r.out;
  {
    const auto sum = ReadJson(top + "/restart/summary.json");
    ASSERT_EQ(sum["restarts"].size(), 1u) << sum.dump();
    EXPECT_NEAR(sum["restarts"][0]["relocalised_at_s"].get<double>(), 9.0, 0.15) << sum.dump();
    EXPECT_EQ(sum["lost"], "");
  }
  const int resumed = PosesAfter(top + "/restart/trajectory.tum", 9.0);
  EXPECT_GE(resumed, 25);  // 29 scans from 9.1 to 12 s
  const auto cr = cross_section(top + "/restart");
  const auto aw = ReadJson(top + "/restart/evaluation/summary.json")["axial_world"];
  std::printf(
      "1.0 s dropout, restarted: %d poses after it; cross-section y / z %.2f / %.2f cm RMSE, "
      "own map %.2f / %.2f; world axial %.1f cm RMSE, %.0f %% within 3 sigma\n",
      resumed, 100 * cr[0], 100 * cr[1], 100 * cr[2], 100 * cr[3],
      100 * aw["error_m"]["rmse"].get<double>(), 100 * aw["within_3sigma"].get<double>());
  EXPECT_LE(cr[2], 0.03);
  EXPECT_LE(cr[3], 0.03);
  {  // evaluate's report names the restart
    std::ifstream in(top + "/restart/evaluation/report.md");
    const std::string report((std::istreambuf_iterator<char>(in)),
                             std::istreambuf_iterator<char>());
    EXPECT_NE(report.find("The window restarted 1 time(s)"), std::string::npos) << report;
    EXPECT_NE(report.find("re-localised at 9.0"), std::string::npos) << report;
  }

  // An IMU spike the lidar cannot contradict: +20 m/s^2 along y over 6.0-6.5 s (within
  // imu.max_accel, so no sample is refused) throws the estimate sideways, out of the 1.5 m
  // tube by 6.4 s. The odometry ends where the body leaves the tube, with a clear error, instead
  // of writing poses outside the tunnel (80 m off before). No pose written is off by more than
  // the tube's radius; before the spike they are within the 3 cm RMSE of the own map (the
  // window's last ones are pulled along: measured 1.5 cm at 6.0 s); the two written within the
  // spike are 35 and 84 cm off (weak: a fit-consistency test would end it sooner).
  {
    std::ofstream out(csv);
    for (const std::string& l : lines) {
      const long long t = l.empty() || l[0] == '#' ? -1 : std::atoll(l.c_str());
      if (t > 6'000'000'000LL && t < 6'500'000'000LL) {
        std::vector<std::string> f = Fields(l);
        ASSERT_EQ(f.size(), 7u) << l;  // t, gyro xyz, acc xyz
        f[5] = std::to_string(std::stod(f[5]) + 20);
        out << f[0];
        for (size_t i = 1; i < f.size(); ++i) out << "," << f[i];
        out << "\n";
      } else {
        out << l << "\n";
      }
    }
  }
  r = Exec("odometry " + ds + " --out " + top + "/spike --max-duration 12");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("left the tunnel"), std::string::npos) << r.out;
  EXPECT_NE(ReadJson(top + "/spike/summary.json")["lost"].get<std::string>().find("6.400 s"),
            std::string::npos);
  EXPECT_GT(PosesAfter(top + "/spike/trajectory.tum", 5.0), 5);
  EXPECT_EQ(PosesAfter(top + "/spike/trajectory.tum", 7.0), 0);
  cross_section(top + "/spike");  // writes own_map_errors.csv
  double before = 0, farthest = 0;
  int n_before = 0, n = 0;
  {
    std::ifstream in(top + "/spike/evaluation/own_map_errors.csv");
    std::string l;
    std::getline(in, l);  // t,axial_travelled,y,z,...
    for (; std::getline(in, l); ++n) {
      double t, s, y, z;
      ASSERT_EQ(std::sscanf(l.c_str(), "%lf,%lf,%lf,%lf", &t, &s, &y, &z), 4) << l;
      farthest = std::max(farthest, std::hypot(y, z));
      if (t <= 6.0) {
        before += y * y + z * z;
        ++n_before;
      }
    }
  }
  ASSERT_GT(n_before, 20);
  std::printf(
      "IMU spike: %d poses, %d after 6.0 s; own-map cross-section before it %.2f cm RMSE, "
      "farthest pose %.2f m off in the cross-section\n",
      n, n - n_before, 100 * std::sqrt(before / n_before), farthest);
  EXPECT_LE(std::sqrt(before / n_before), 0.03);
  EXPECT_LT(farthest, 1.5);  // the tube's radius
  // timing.csv's fit_offset (the tube the scan sees, from the map at the solved pose) shows
  // the disagreement: centimetres before the spike (24 seeds of the 60 s flight: p99 6 cm, max
  // 20 cm), 22 / 61 / 119 / 197 cm at 6.1-6.4 s.
  {
    std::ifstream in(top + "/spike/timing.csv");
    std::string l;
    std::getline(in, l);
    const int k = Column(l, "fit_offset");
    ASSERT_GE(k, 0) << l;
    double quiet = 0, last = 0;
    for (std::string row; std::getline(in, row);) {
      const std::vector<std::string> c = Fields(row);
      ASSERT_GT(c.size(), static_cast<size_t>(k)) << row;
      const double t = std::atof(c[0].c_str()) * 1e-9, d = std::atof(c[k].c_str());
      if (c[k] == "nan") continue;
      if (t < 6.0) quiet = std::max(quiet, d);
      last = d;
    }
    std::printf("fit_offset: max %.3f m before the spike, %.3f m at the last keyframe\n", quiet,
                last);
    EXPECT_LT(quiet, 0.1);
    EXPECT_GT(last, 0.3);
  }
}

// Lidar dropouts: the scans of 7.0-11.0 s removed from the 25 s flight (the robot flies
// ~11 m unseen at up to 3.5 m/s). The first scans after it see the tube from beyond the
// map's end; the map is bridged across the gap (map_builder.max_bridge) and the odometry goes
// on. Without the bridge the map cannot grow, no point of later scans lies on it, and the
// estimate is given up 20 keyframes later ("left its map", window.max_blind_keyframes): those
// keyframes, placed by the IMU alone, are not written (before: the window flew on the IMU
// alone to the end, 30 s and 3.8 m RMSE on the 60 s flight's 2.5 s dropout).
TEST(Odometry, LidarDropoutsAreBridgedOrEndTheOdometry) {
  const std::string top = tunnelsam::test::TempDir("odometry_lidar_dropout");
  const std::string ds = top + "/flight";
  RunResult r = Exec("simulate --preset center-hill --duration 25 --cameras 0 --out " + ds);
  ASSERT_EQ(r.code, 0) << r.out;
  const std::string csv = ds + "/mav0/lidar0/data.csv";
  ASSERT_EQ(WriteWithout(csv, ReadLines(csv), 7'000'000'000LL, 11'000'000'000LL), 39u);  // 10 Hz
  r = Exec("odometry " + ds + " --out " + top + "/bridged --max-duration 16");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("across a gap"), std::string::npos) << r.out;
  EXPECT_EQ(ReadJson(top + "/bridged/summary.json")["lost"], "");
  const int after = PosesAfter(top + "/bridged/trajectory.tum", 11.0);
  EXPECT_GE(after, 45);  // 50 scans from 11.0 to 16 s
  r = Exec("evaluate " + top + "/bridged --gt " + ds + " --no-plots");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto own = ReadJson(top + "/bridged/evaluation/summary.json")["own_map"];
  std::printf("lidar dropout 7.0-11.0 s bridged: %d poses after it, own map y / z %.2f / %.2f cm\n",
              after, 100 * own["cross_section_y_m"]["rmse"].get<double>(),
              100 * own["cross_section_z_m"]["rmse"].get<double>());
  EXPECT_LE(own["cross_section_y_m"]["rmse"].get<double>(), 0.03);
  EXPECT_LE(own["cross_section_z_m"]["rmse"].get<double>(), 0.03);

  {
    std::ofstream cfg(top + "/no_bridge.yaml");
    cfg << "map_builder:\n  max_bridge: 0\n";
  }
  r = Exec("--config " + top + "/no_bridge.yaml odometry " + ds + " --out " + top +
           "/unbridged --max-duration 16");
  ASSERT_EQ(r.code, 0) << r.out;
  const std::string lost = ReadJson(top + "/unbridged/summary.json")["lost"].get<std::string>();
  EXPECT_NE(lost.find("left its map"), std::string::npos) << lost;
  EXPECT_GT(PosesAfter(top + "/unbridged/trajectory.tum", 5.0), 10);  // before the dropout
  EXPECT_EQ(PosesAfter(top + "/unbridged/trajectory.tum", 7.0), 0);   // the IMU-only ones dropped
  // timing.csv says so too: no keyframe after 7 s, the dropped ones named.
  int dropped = 0;
  for (const std::string& line : ReadLines(top + "/unbridged/timing.csv")) {
    if (line.empty() || !std::isdigit(static_cast<unsigned char>(line[0]))) continue;
    const size_t comma = line.find(',');
    if (std::stoll(line.substr(0, comma)) <= 7'000'000'000LL) continue;
    EXPECT_EQ(line.substr(comma, 3), ",0,") << line;
    dropped += line.find("dropped later: the estimate left its map") != std::string::npos;
  }
  EXPECT_GE(dropped, 10);
}

// Tags end to end: a short flight rendered with four cameras at 640 x 512, 2 Hz, taking off
// under the start of the ceiling tag line; `batch` detects the tags in the images
// (libapriltag), maps them and writes tags.yaml, tag_views.csv and tag_keyframes.csv;
// `evaluate` scores the axial error while tags are in view and the tag map against
// groundtruth/tags.yaml. The batch: axial <= 5 cm in view (issue 7), tag map median position
// <= 2 cm and rotation <= 2 deg (the max is printed: a tag seen from afar only is off by
// ~7 cm). The window: RMS <= 5 cm in view (printed next to the same window without tags; at
// 2 Hz the tags do not improve this short window: 3.3 cm against 2.1 cm without on
// 2026-12-20, docs/ESTIMATOR.md). A corrupt image is a logged skip naming the file.
TEST(Odometry, TagsFromRenderedImages) {
  namespace fs = std::filesystem;
  const std::string top = tunnelsam::test::TempDir("odometry_tags");
  const std::string ds = top + "/flight";
  {
    std::ofstream(top + "/sim.yaml") << "sim:\n  flight:\n    reach_gate: false\n    start_s: 7\n"
                                        "    hover_time: 1\n    climb_time: 2\n";
  }
  RunResult r = Exec("--config " + top +
                     "/sim.yaml simulate --preset center-hill --duration 12 "
                     "--camera-scale 0.5 --camera-rate 2 --out " +
                     ds);
  ASSERT_EQ(r.code, 0) << r.out;
  const std::string bad = ds + "/mav0/cam0/data/6000000000.png";
  ASSERT_TRUE(fs::exists(bad));
  { std::ofstream(bad, std::ios::trunc) << "not a png"; }
  r = Exec("batch " + ds + " --out " + top + "/batch");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("6000000000.png"), std::string::npos) << r.out;
  for (const std::string& d : {top + "/batch", top + "/batch/window"}) {
    for (const char* f : {"tags.yaml", "tag_views.csv", "tag_keyframes.csv"}) {
      EXPECT_TRUE(fs::exists(d + "/" + f)) << d << "/" << f;
    }
    r = Exec("evaluate " + d + " --gt " + ds + " --no-plots");
    ASSERT_EQ(r.code, 0) << r.out;
    const auto tags = ReadJson(d + "/evaluation/summary.json")["tags"];
    std::printf(
        "%s: %d keyframes with tags; axial error in view RMS %.2f / max %.2f cm (own map "
        "%.2f / %.2f cm); %d tags, position error median %.2f / max %.2f cm, rotation "
        "median %.2f deg\n",
        d.c_str(), tags["keyframes_in_view"].get<int>(),
        100 * tags["axial_in_view_m"]["rmse"].get<double>(),
        100 * tags["axial_in_view_m"]["max"].get<double>(),
        100 * tags["own_map_axial_in_view_m"]["rmse"].get<double>(),
        100 * tags["own_map_axial_in_view_m"]["max"].get<double>(), tags["mapped"].get<int>(),
        100 * tags["position_error_m"]["median"].get<double>(),
        100 * tags["position_error_m"]["max"].get<double>(),
        tags["rotation_error_deg"]["median"].get<double>());
    EXPECT_GE(tags["keyframes_in_view"].get<int>(), 15);
    EXPECT_GE(tags["mapped"].get<int>(), 5);
    EXPECT_EQ(tags["not_in_truth"].get<int>(), 0);
    // The batch writes every tag's marginal sigmas (TagSLAM's position_noise /
    // rotation_noise), the window none.
    int ids = 0, sigmas = 0;
    {
      std::ifstream y(d + "/tags.yaml");
      for (std::string line; std::getline(y, line);) {
        ids += line.find("- id:") != std::string::npos;
        sigmas += line.find("position_noise:") != std::string::npos;
      }
    }
    EXPECT_GE(ids, 5) << d;
    const bool window = d.find("window") != std::string::npos;
    EXPECT_EQ(sigmas, window ? 0 : ids) << d;
    if (window) continue;  // below, against no tags
    EXPECT_LE(tags["axial_in_view_m"]["max"].get<double>(), 0.05);
    EXPECT_LE(tags["own_map_axial_in_view_m"]["max"].get<double>(), 0.05);
    EXPECT_LE(tags["position_error_m"]["median"].get<double>(), 0.02);
    EXPECT_LE(tags["rotation_error_deg"]["median"].get<double>(), 2.0);
  }
  // The window at 2 Hz (a tag ties at most two keyframes of the 0.8 s window before its
  // detections go into the marginalisation prior), against the same window without tags.
  { std::ofstream(top + "/no_tags.yaml") << "factors:\n  tags:\n    enabled: false\n"; }
  r = Exec("--config " + top + "/no_tags.yaml odometry " + ds + " --out " + top + "/no_tags");
  ASSERT_EQ(r.code, 0) << r.out;
  fs::copy_file(top + "/batch/window/tag_views.csv", top + "/no_tags/tag_views.csv");
  r = Exec("evaluate " + top + "/no_tags --gt " + ds + " --no-plots");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto with = ReadJson(top + "/batch/window/evaluation/summary.json")["tags"];
  const auto without = ReadJson(top + "/no_tags/evaluation/summary.json")["tags"];
  std::printf("window without tags: axial error in view RMS %.2f / max %.2f cm\n",
              100 * without["axial_in_view_m"]["rmse"].get<double>(),
              100 * without["axial_in_view_m"]["max"].get<double>());
  EXPECT_LE(with["axial_in_view_m"]["rmse"].get<double>(), 0.05);
  const auto sum = ReadJson(top + "/batch/summary.json");
  EXPECT_EQ(sum["tags"]["image_errors"].get<int>(), 1);
  EXPECT_GT(sum["tags"]["observations_used"].get<int>(), 50);
}

}  // namespace

// Mutated inputs never crash a command (the brief's "no crash on any input"): seeded random
// edits of a real TagSLAM case — its three YAML files and its detection bag — each run
// through `tunnelsam tags` in its own process. Every run must end with exit code 0 (then
// with finite poses) or 2 (an error message), never a signal or a hang. The first version
// of this check found a rotation vector whose norm overflows and NaN odometry poses
// aborting inside Ceres (tests/core/tagslam_io_test.cc and tests/solvers/tag_slam_test.cc
// now pin those two).
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "core/io/ros_bag.h"
#include "tests/apps/run_cli.h"
#include "tests/test_util.h"

namespace tunnelsam {
namespace {

namespace fs = std::filesystem;

std::vector<std::string> Lines(const std::string& s) {
  std::vector<std::string> v;
  std::istringstream in(s);
  for (std::string l; std::getline(in, l);) v.push_back(l);
  return v;
}

// One to three line edits of a YAML text: delete, duplicate, re-indent, or a value replaced.
std::string MutateYaml(const std::string& text, std::mt19937* rng, std::string* desc) {
  static const char* kValues[] = {".nan", "-1", "0",      "1e308", "-1e308",
                                  ".inf", "[]", "{}",     "\"x\"", "[1, 2",
                                  "",     "~",  "1e-320", "-0",    "[.nan, 1]"};
  std::vector<std::string> l = Lines(text);
  const int edits = 1 + static_cast<int>((*rng)() % 3);
  for (int e = 0; e < edits && !l.empty(); ++e) {
    const size_t k = (*rng)() % l.size();
    switch ((*rng)() % 4) {
      case 0:
        l.erase(l.begin() + static_cast<long>(k));
        *desc += " delete line " + std::to_string(k + 1);
        break;
      case 1:
        l.insert(l.begin() + static_cast<long>(k), l[k]);
        *desc += " duplicate line " + std::to_string(k + 1);
        break;
      case 2:
        l[k] = " " + l[k];
        *desc += " indent line " + std::to_string(k + 1);
        break;
      default: {
        const std::string v = kValues[(*rng)() % (sizeof kValues / sizeof *kValues)];
        const size_t colon = l[k].find(':');
        l[k] = colon == std::string::npos ? v : l[k].substr(0, colon + 1) + " " + v;
        *desc += " line " + std::to_string(k + 1) + " value '" + v + "'";
      }
    }
  }
  std::string out;
  for (const std::string& s : l) out += s + "\n";
  return out;
}

// A bag truncated, with random bytes, or with a zeroed range.
std::string MutateBag(std::string b, std::mt19937* rng, std::string* desc) {
  switch ((*rng)() % 3) {
    case 0: {
      const size_t n = (*rng)() % b.size();
      b.resize(n);
      *desc += " truncated to " + std::to_string(n) + " bytes";
      break;
    }
    case 1: {
      const int n = 1 + static_cast<int>((*rng)() % 200);
      for (int i = 0; i < n; ++i) b[(*rng)() % b.size()] = static_cast<char>((*rng)() % 256);
      *desc += " " + std::to_string(n) + " random bytes";
      break;
    }
    default: {
      const size_t at = (*rng)() % b.size(),
                   n = std::min<size_t>(1 + (*rng)() % 4096, b.size() - at);
      std::fill(b.begin() + static_cast<long>(at), b.begin() + static_cast<long>(at + n), '\0');
      *desc += " " + std::to_string(n) + " bytes zeroed at " + std::to_string(at);
    }
  }
  return b;
}

TEST(MutatedInputs, TagsCommandEndsWithAResultOrAnErrorNeverACrash) {
  const std::string src = test::SharedDataDir() + "/tagslam_test/test_22";
  if (test::SharedDataDir().empty() || !fs::exists(src)) {
    GTEST_SKIP() << "tagslam_test data not found";
  }
  const std::string top = test::TempDir("fuzz_tags");
  ASSERT_TRUE(Bunzip2(src + "/tag_detections.bag.bz2", top + "/orig.bag").ok());
  const std::string bag = test::ReadFileBytes(top + "/orig.bag");
  const std::vector<std::string> yamls = {"tagslam.yaml", "cameras.yaml", "camera_poses.yaml"};
  std::map<std::string, std::string> yaml_text;
  for (const std::string& y : yamls) yaml_text[y] = test::ReadFileBytes(src + "/" + y);
  ASSERT_GT(bag.size(), 1000u);
  // TUNNELSAM_FUZZ_RUNS / TUNNELSAM_FUZZ_SEED for a longer run by hand (CI: 40 runs, ~4 s).
  const char* runs_env = std::getenv("TUNNELSAM_FUZZ_RUNS");
  const char* seed_env = std::getenv("TUNNELSAM_FUZZ_SEED");
  const int runs = runs_env ? std::atoi(runs_env) : 40;
  std::mt19937 rng(seed_env ? static_cast<unsigned>(std::atol(seed_env)) : 20261220u);
  const std::string dir = top + "/case", out = top + "/out";
  int results = 0, errors = 0;
  for (int i = 0; i < runs; ++i) {
    fs::remove_all(dir);
    fs::remove_all(out);
    fs::create_directories(dir);
    std::string desc;
    const size_t which = rng() % 4;  // a YAML file or the bag
    for (const std::string& y : yamls) {
      std::string text = yaml_text[y];
      if (which < yamls.size() && y == yamls[which]) {
        desc = y + ":";
        text = MutateYaml(text, &rng, &desc);
      }
      std::ofstream(dir + "/" + y) << text;
    }
    std::string b = bag;
    if (which == yamls.size()) {
      desc = "bag:";
      b = MutateBag(b, &rng, &desc);
    }
    std::ofstream(dir + "/tag_detections.bag", std::ios::binary) << b;
    const test::RunResult r = test::RunCli("tags " + dir + " --out " + out, "timeout 60 ");
    ASSERT_TRUE(r.code == 0 || r.code == 2)
        << "mutation " << i << " (" << desc << "): exit " << r.code << "\n"
        << r.out.substr(r.out.size() > 2000 ? r.out.size() - 2000 : 0);
    if (r.code == 0) {
      ++results;
      const std::string sol = test::ReadFileBytes(out + "/solution.csv");
      EXPECT_FALSE(sol.empty()) << desc;
      EXPECT_EQ(sol.find("nan"), std::string::npos) << desc;
      EXPECT_EQ(sol.find("inf"), std::string::npos) << desc;
    } else {
      ++errors;
      EXPECT_NE(r.out.find("error"), std::string::npos) << desc << "\n" << r.out;
    }
  }
  std::printf("%d mutated cases: %d solved, %d errors\n", runs, results, errors);
  // Both outcomes occur (the mutations are neither all harmless nor all fatal).
  EXPECT_GT(results, runs / 10);
  EXPECT_GT(errors, runs / 10);
}

}  // namespace
}  // namespace tunnelsam

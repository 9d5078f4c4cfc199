// Runs the real `tunnelsam` binary as a user would.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "tests/test_util.h"

namespace tunnelsam {
namespace {

struct RunResult {
  int code;
  std::string out;
};

RunResult Exec(const std::string& args) {
  const std::string cmd = std::string(TUNNELSAM_BIN) + " " + args + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  std::string out;
  std::array<char, 4096> buf;
  while (size_t n = fread(buf.data(), 1, buf.size(), p)) out.append(buf.data(), n);
  const int status = pclose(p);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

TEST(Cli, HelpAndVersion) {
  RunResult r = Exec("--help");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.out.find("info"), std::string::npos);
  EXPECT_NE(r.out.find("demo"), std::string::npos);
  r = Exec("--version");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.out.find("tunnelsam 0."), std::string::npos);
  r = Exec("");
  EXPECT_NE(r.code, 0);  // a subcommand is required
  r = Exec("frobnicate");
  EXPECT_NE(r.code, 0);
}

TEST(Cli, DemoThenInfo) {
  const std::string dir = test::TempDir("cli_demo");
  RunResult r = Exec("demo --out " + dir + " --frames 3 --scale 0.05");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("demo OK"), std::string::npos) << r.out;
  EXPECT_TRUE(std::filesystem::exists(dir + "/map.ply"));
  EXPECT_TRUE(std::filesystem::exists(dir + "/config.yaml"));
  r = Exec("info " + dir + "/dataset --json");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out.substr(r.out.find('{')));
  EXPECT_EQ(j["sensors"]["cam0"]["count"], 3);
  EXPECT_NEAR(j["sensors"]["cam0"]["rate_hz"].get<double>(), 20.0, 1e-9);
  EXPECT_EQ(j["groundtruth"]["count"], 3);
  EXPECT_GT(j["groundtruth_map"]["knots"].get<int>(), 50);
  // stdout carries only the JSON (logs go to stderr).
  const std::string only_stdout =
      std::string(TUNNELSAM_BIN) + " info " + dir + "/dataset --json --deep 2>/dev/null";
  FILE* p = popen(only_stdout.c_str(), "r");
  std::string js;
  std::array<char, 4096> buf;
  while (size_t n = fread(buf.data(), 1, buf.size(), p)) js.append(buf.data(), n);
  EXPECT_EQ(pclose(p), 0);
  const auto deep = nlohmann::json::parse(js);
  EXPECT_EQ(deep["files"]["cam0"]["unreadable"], 0);
  EXPECT_EQ(deep["files"]["cam0"]["wrong_resolution"], 0);
  // A corrupted image is found by --deep.
  for (const auto& e : std::filesystem::directory_iterator(dir + "/dataset/mav0/cam0/data")) {
    std::ofstream(e.path()) << "not a png";
    break;
  }
  r = Exec("info " + dir + "/dataset --deep");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.out.find("\"unreadable\":1"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("cannot decode"), std::string::npos) << r.out;
  r = Exec("info " + dir + "/dataset");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.out.find("cam0"), std::string::npos) << r.out;
  std::filesystem::remove_all(dir);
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
}  // namespace tunnelsam

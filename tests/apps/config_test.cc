#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "apps/app_config.h"
#include "apps/config_yaml.h"
#include "tests/test_util.h"

namespace tunnelsam::app {
namespace {

std::string WriteFile(const std::string& dir, const std::string& name, const std::string& text) {
  const std::string p = dir + "/" + name;
  std::ofstream(p) << text;
  return p;
}

TEST(Config, LoadsOverDefaultsAndRoundTrips) {
  const std::string dir = test::TempDir("config");
  Config c;
  ASSERT_TRUE(LoadConfig(WriteFile(dir, "a.yaml", "map:\n  chord: 0.75\n  alpha_o: 2\n"), &c).ok());
  EXPECT_DOUBLE_EQ(c.map.chord, 0.75);
  EXPECT_DOUBLE_EQ(c.map.alpha_o, 2);
  EXPECT_DOUBLE_EQ(c.map.alpha_p, MapConfig().alpha_p);  // untouched default
  // The effective configuration, written and read back, gives the same values.
  Config d;
  ASSERT_TRUE(LoadConfig(WriteFile(dir, "eff.yaml", ConfigToYaml(c)), &d).ok());
  EXPECT_EQ(ConfigToYaml(c), ConfigToYaml(d));
  EXPECT_NE(ConfigToYaml(c).find("# nominal knot spacing"), std::string::npos);
  Config e;
  EXPECT_TRUE(LoadConfig(WriteFile(dir, "empty.yaml", ""), &e).ok());
  std::filesystem::remove_all(dir);
}

void ExpectConfigError(const std::string& text, const std::string& where, const std::string& what) {
  const std::string dir = test::TempDir("config_err");
  Config c;
  const Status st = LoadConfig(WriteFile(dir, "c.yaml", text), &c);
  ASSERT_FALSE(st.ok()) << text;
  EXPECT_NE(st.message().find(where), std::string::npos) << st.message();
  EXPECT_NE(st.message().find(what), std::string::npos) << st.message();
  std::filesystem::remove_all(dir);
}

TEST(Config, RejectsBadInput) {
  ExpectConfigError("map:\n  chord: 0.5\n  cord: 1\n", "c.yaml:3", "unknown key 'map.cord'");
  ExpectConfigError("mapp:\n  chord: 0.5\n", "c.yaml:1", "unknown key 'mapp'");
  ExpectConfigError("map:\n  chord: fast\n", "c.yaml:2", "'map.chord': expected a number");
  ExpectConfigError("map:\n  samples_per_segment: 2.5\n", "c.yaml:2", "expected an integer");
  ExpectConfigError("map: 3\n", "c.yaml:1", "must be a mapping");
  ExpectConfigError("map:\n  chord: -1\n", "c.yaml", "map.chord must be > 0");
  ExpectConfigError("map:\n  chord: [1, 2\n", "c.yaml:", "YAML parse error");
  ExpectConfigError("info:\n  gap_factor: 0.5\n", "c.yaml", "info.gap_factor");
  ExpectConfigError("window:\n  trust_region_strategy: newton\n", "c.yaml",
                    "trust_region_strategy levenberg_marquardt or dogleg");
  ExpectConfigError("window:\n  max_trust_region: -1\n", "c.yaml", "max_trust_region >= 0");
  Config c;
  const Status st = LoadConfig("/nonexistent/c.yaml", &c);
  EXPECT_NE(st.message().find("/nonexistent/c.yaml"), std::string::npos);
}

}  // namespace
}  // namespace tunnelsam::app

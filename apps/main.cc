// tunnelsam: the command-line entry. The tag SLAM (`tags`, `tags compare`) runs here, in a
// binary without PCL and OpenCV's image codecs, because loading those (~170 shared
// libraries: VTK, GDAL, GDCM, ...) takes ~0.3 s of relocations before main() — as long as
// the whole solve of a small TagSLAM case. Every other command line (other subcommands,
// --help, --version, a config with sections beyond `tagslam`, which only the full
// configuration validates) is handed unchanged to tunnelsam-full next to this binary
// (execv: same process, exit code and signals).
#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "apps/cli_main.h"
#include "apps/cmd_tagslam.h"

namespace tunnelsam::app {
namespace {

// The configuration of the commands served here.
struct TagsConfig {
  TagSlamConfig tagslam;
  bool IsValid(std::string* why) const { return tagslam.IsValid(why); }
  template <class V>
  void Visit(V& v) {
    v.Section("tagslam", tagslam);
  }
};

// Whether this binary serves the command line: the subcommand is `tags` and the config file,
// if any, is a mapping of only the sections TagsConfig has (anything unreadable goes to the
// full binary, which reports it as it reports any config error).
bool ServedHere(int argc, char** argv) {
  std::string config;
  const char* command = nullptr;
  for (int i = 1; i < argc && !command; ++i) {
    const std::string a = argv[i];
    if (a == "--config" && i + 1 < argc) {
      config = argv[++i];
    } else if (a.rfind("--config=", 0) == 0) {
      config = a.substr(9);
    } else if (a == "-v" || a == "--verbose") {
    } else if (!a.empty() && a[0] == '-') {
      return false;
    } else {
      command = argv[i];
    }
  }
  if (!command || std::strcmp(command, "tags") != 0) return false;
  if (config.empty()) return true;
  try {
    const YAML::Node root = YAML::LoadFile(config);
    if (root.IsNull()) return true;
    if (!root.IsMap()) return false;
    for (const auto& kv : root) {
      if (kv.first.as<std::string>() != "tagslam") return false;
    }
    return true;
  } catch (const std::exception&) {
    return false;
  }
}

int RunFull(char** argv) {
  std::error_code ec;
  const std::filesystem::path self = std::filesystem::read_symlink("/proc/self/exe", ec);
  const std::string full =
      (ec ? std::filesystem::path(argv[0]) : self).parent_path() / "tunnelsam-full";
  execv(full.c_str(), argv);
  std::fprintf(stderr, "tunnelsam: cannot run %s: %s\n", full.c_str(), std::strerror(errno));
  return 3;
}

}  // namespace
}  // namespace tunnelsam::app

int main(int argc, char** argv) {
  using namespace tunnelsam::app;
  if (!ServedHere(argc, argv)) return RunFull(argv);
  return RunCli<TagsConfig>(argc, argv, [](CLI::App& app, CliGlobals<TagsConfig>& g) {
    RegisterTagSlam(
        app, g.config.tagslam, [&g] { return ConfigYaml(g.config); }, &g.exit_code);
  });
}

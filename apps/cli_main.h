// The process frame both binaries share (apps/main.cc, apps/main_full.cc): global options
// (--config, -v, --version), logs on stderr, the configuration loaded before any command
// runs, and every error an exit code instead of an abort.
#pragma once

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <string>

#include "apps/app_util.h"
#include "apps/config_yaml.h"

#ifndef TUNNELSAM_VERSION
#define TUNNELSAM_VERSION "unknown"
#endif

namespace tunnelsam::app {

template <class C>
struct CliGlobals {
  std::string config_path;  // --config
  bool verbose = false;     // --verbose
  C config;                 // loaded before any command runs
  int exit_code = 0;
};

// register_commands(CLI::App&, CliGlobals<C>&) adds the subcommands.
template <class C, class Register>
int RunCli(int argc, char** argv, Register register_commands) {
  ConfigureProcess();
  CLI::App app{"tunnelsam: factor-graph smoothing SLAM for tunnels, penstocks and pipes"};
  app.set_version_flag("--version", std::string("tunnelsam ") + TUNNELSAM_VERSION);
  app.require_subcommand(1);
  CliGlobals<C> g;
  app.add_option("--config", g.config_path, "YAML configuration (unknown keys are errors)");
  app.add_flag("-v,--verbose", g.verbose, "debug logging");
  // Logs go to stderr so that stdout carries only results (e.g. `info --json`).
  spdlog::set_default_logger(spdlog::stderr_color_mt("tunnelsam"));
  app.parse_complete_callback([&] {
    spdlog::set_pattern("[%H:%M:%S.%e] [%^%l%$] %v");
    spdlog::set_level(g.verbose ? spdlog::level::debug : spdlog::level::info);
    if (!g.config_path.empty()) {
      if (Status st = LoadConfigFile(g.config_path, &g.config); !st.ok()) {
        throw CLI::ValidationError("--config", st.message());
      }
    }
    spdlog::info("effective configuration:\n{}", ConfigYaml(g.config));
  });
  register_commands(app, g);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    // Last line of defence: report, never abort with a core dump.
    spdlog::error("unexpected error: {}", e.what());
    return 3;
  }
  return g.exit_code;
}

}  // namespace tunnelsam::app

// tunnelsam: one binary, subcommands (CLI11).
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>

#include "apps/app_util.h"
#include "apps/commands.h"
#include "apps/config_yaml.h"

#ifndef TUNNELSAM_VERSION
#define TUNNELSAM_VERSION "unknown"
#endif

int main(int argc, char** argv) {
  using namespace tunnelsam;
  app::ConfigureProcess();
  CLI::App app{"tunnelsam: factor-graph smoothing SLAM for tunnels, penstocks and pipes"};
  app.set_version_flag("--version", std::string("tunnelsam ") + TUNNELSAM_VERSION);
  app.require_subcommand(1);
  app::GlobalOptions g;
  app.add_option("--config", g.config_path, "YAML configuration (unknown keys are errors)");
  app.add_flag("-v,--verbose", g.verbose, "debug logging");
  // Logs go to stderr so that stdout carries only results (e.g. `info --json`).
  spdlog::set_default_logger(spdlog::stderr_color_mt("tunnelsam"));
  app.parse_complete_callback([&] {
    spdlog::set_pattern("[%H:%M:%S.%e] [%^%l%$] %v");
    spdlog::set_level(g.verbose ? spdlog::level::debug : spdlog::level::info);
    if (!g.config_path.empty()) {
      if (Status st = app::LoadConfig(g.config_path, &g.config); !st.ok()) {
        throw CLI::ValidationError("--config", st.message());
      }
    }
    spdlog::info("effective configuration:\n{}", app::ConfigToYaml(g.config));
  });
  app::RegisterInfo(app, g);
  app::RegisterSimulate(app, g);
  app::RegisterImu(app, g);
  app::RegisterFit(app, g);
  app::RegisterEvaluate(app, g);
  app::RegisterOdometry(app, g);
  app::RegisterTags(app, g);
  app::RegisterBenchmark(app, g);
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

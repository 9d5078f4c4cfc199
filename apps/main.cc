// tunnelsam: one binary, subcommands (CLI11).
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>

#include "apps/commands.h"
#include "apps/config_yaml.h"

#ifndef TUNNELSAM_VERSION
#define TUNNELSAM_VERSION "unknown"
#endif

int main(int argc, char** argv) {
  using namespace tunnelsam;
  CLI::App app{"tunnelsam: factor-graph smoothing SLAM for tunnels, penstocks and pipes"};
  app.set_version_flag("--version", std::string("tunnelsam ") + TUNNELSAM_VERSION);
  app.require_subcommand(1);
  app::GlobalOptions g;
  app.add_option("--config", g.config_path, "YAML configuration (unknown keys are errors)");
  app.add_flag("-v,--verbose", g.verbose, "debug logging");
  app.parse_complete_callback([&] {
    spdlog::set_pattern("[%H:%M:%S.%e] [%^%l%$] %v");
    spdlog::set_level(g.verbose ? spdlog::level::debug : spdlog::level::info);
    if (!g.config_path.empty()) {
      if (Status st = app::LoadConfig(g.config_path, &g.config); !st.ok()) {
        throw CLI::ValidationError("--config", st.message());
      }
    }
  });
  app::RegisterInfo(app, g);
  app::RegisterDemo(app, g);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  return g.exit_code;
}

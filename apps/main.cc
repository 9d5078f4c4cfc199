// tunnelsam: one binary, subcommands (CLI11).
#include <malloc.h>
#include <omp.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <cstdlib>

#include "apps/commands.h"
#include "apps/config_yaml.h"

#ifndef TUNNELSAM_VERSION
#define TUNNELSAM_VERSION "unknown"
#endif

int main(int argc, char** argv) {
  using namespace tunnelsam;
  // Keep freed large blocks in the heap instead of unmapping them (glibc's default returns
  // every block over its dynamic mmap threshold to the kernel, and the next Jacobian or
  // Schur complement of the same size page-faults it back in: test_14 94 k -> 66 k page
  // faults, 6.25 -> 5.94 s).
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
  // One core unless asked otherwise: SuiteSparse's CHOLMOD (5.12, Debian 12) runs parts of
  // its supernodal factorisation in OpenMP regions with a compiled-in num_threads(4), which
  // OMP_NUM_THREADS does not limit; on 2 cores those threads cost 120 k context switches and
  // 0.8 s of test_14's 3.1 s final batch (bench/tagslam_bench.sh). No active parallel level
  // makes every OpenMP region run on the calling thread. OMP_MAX_ACTIVE_LEVELS or
  // OMP_THREAD_LIMIT in the environment leave the choice to the user.
  if (!std::getenv("OMP_MAX_ACTIVE_LEVELS") && !std::getenv("OMP_THREAD_LIMIT")) {
    omp_set_max_active_levels(0);
  }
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

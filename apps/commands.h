// Subcommands of the `tunnelsam` CLI. Each Register* adds its CLI11 subcommand; the
// callback runs the command and stores the exit code.
#pragma once

#include <CLI/CLI.hpp>
#include <string>

#include "apps/app_config.h"
#include "apps/cli_main.h"

namespace tunnelsam::app {

using GlobalOptions = CliGlobals<Config>;

void RegisterInfo(CLI::App& app, GlobalOptions& g);
void RegisterSimulate(CLI::App& app, GlobalOptions& g);
void RegisterImu(CLI::App& app, GlobalOptions& g);
void RegisterFit(CLI::App& app, GlobalOptions& g);
void RegisterEvaluate(CLI::App& app, GlobalOptions& g);
void RegisterOdometry(CLI::App& app, GlobalOptions& g);
void RegisterTags(CLI::App& app, GlobalOptions& g);
void RegisterBenchmark(CLI::App& app, GlobalOptions& g);

}  // namespace tunnelsam::app

// tunnelsam-full: every subcommand (CLI11) with the whole configuration. `tunnelsam`
// (apps/main.cc) runs it for everything but the tag SLAM.
#include "apps/cli_main.h"
#include "apps/commands.h"

int main(int argc, char** argv) {
  using namespace tunnelsam::app;
  return RunCli<Config>(argc, argv, [](CLI::App& app, GlobalOptions& g) {
    RegisterInfo(app, g);
    RegisterSimulate(app, g);
    RegisterImu(app, g);
    RegisterFit(app, g);
    RegisterEvaluate(app, g);
    RegisterOdometry(app, g);
    RegisterTags(app, g);
    RegisterBenchmark(app, g);
  });
}

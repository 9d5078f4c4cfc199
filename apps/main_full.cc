// tunnelsam-full: every subcommand (CLI11) with the whole configuration. `tunnelsam`
// (apps/main.cc) runs it for everything but the tag SLAM.
#include <pcl/console/print.h>

#include <cstring>

#include "apps/cli_main.h"
#include "apps/commands.h"

int main(int argc, char** argv) {
  using namespace tunnelsam::app;
  // PCL prints console errors of its own for outcomes the callers handle: the end-wall RANSAC
  // finding no plane in a scan is an answer ("RANSAC found no model. Error segmenting the
  // model!"), not a failure. They are shown with --verbose only.
  bool verbose = false;
  for (int i = 1; i < argc; ++i) {
    verbose = verbose || !std::strcmp(argv[i], "-v") || !std::strcmp(argv[i], "--verbose");
  }
  pcl::console::setVerbosityLevel(verbose ? pcl::console::L_WARN : pcl::console::L_ALWAYS);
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

#include "apps/app_util.h"

#include <spdlog/spdlog.h>
#include <sys/resource.h>

#include <cstdlib>
#include <filesystem>

#ifndef TUNNELSAM_SCRIPTS_DIR
#define TUNNELSAM_SCRIPTS_DIR "scripts"
#endif

namespace tunnelsam::app {

bool RunPlotScript(const std::string& name, const std::string& dir) {
  const std::string script = std::string(TUNNELSAM_SCRIPTS_DIR) + "/" + name;
  // Debian's interpreter first: python3-matplotlib installs there, while a PATH python3
  // may be a pyenv/venv one without it.
  const std::string python =
      std::filesystem::exists("/usr/bin/python3") ? "/usr/bin/python3" : "python3";
  const std::string cmd = python + " '" + script + "' '" + dir + "' 2>&1";
  if (std::system(cmd.c_str()) != 0) {
    spdlog::warn("plots skipped: '{}' failed (python3-matplotlib installed?)", cmd);
    return false;
  }
  return true;
}

double PeakRssMb() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_maxrss / 1024.0;  // kB on Linux
}

}  // namespace tunnelsam::app

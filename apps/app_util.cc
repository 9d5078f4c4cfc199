#include "apps/app_util.h"

#include <malloc.h>
#include <omp.h>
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

void ConfigureProcess() {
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
  // makes every OpenMP region run on the calling thread.
  if (!std::getenv("OMP_MAX_ACTIVE_LEVELS") && !std::getenv("OMP_THREAD_LIMIT")) {
    omp_set_max_active_levels(0);
  }
}

}  // namespace tunnelsam::app

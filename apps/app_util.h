// Small helpers the commands share.
#pragma once

#include <string>

namespace tunnelsam::app {

// Runs one of the repository's plotting scripts (scripts/<name>, Debian's python3-matplotlib)
// on an output folder; a missing interpreter or library is a warning, not an error.
bool RunPlotScript(const std::string& name, const std::string& dir);

// Peak resident memory of this process so far [MB].
double PeakRssMb();

// Process-wide settings `tunnelsam` makes before anything runs (see the .cc): OpenMP regions
// inactive (one core, unless OMP_MAX_ACTIVE_LEVELS or OMP_THREAD_LIMIT is set) and glibc
// keeping freed large blocks for reuse.
void ConfigureProcess();

}  // namespace tunnelsam::app

// Small helpers the commands share.
#pragma once

#include <string>

namespace tunnelsam::app {

// Runs one of the repository's plotting scripts (scripts/<name>, Debian's python3-matplotlib)
// on an output folder; a missing interpreter or library is a warning, not an error.
bool RunPlotScript(const std::string& name, const std::string& dir);

// Peak resident memory of this process so far [MB].
double PeakRssMb();

}  // namespace tunnelsam::app

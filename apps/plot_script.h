// Runs one of the repository's plotting scripts (scripts/<name>, Debian's python3-matplotlib)
// on an output folder; a missing interpreter or library is a warning, not an error.
#pragma once

#include <string>

namespace tunnelsam::app {

bool RunPlotScript(const std::string& name, const std::string& dir);

}  // namespace tunnelsam::app

#include "core/common/status.h"

namespace tunnelsam {

std::string Where(const std::string& path, int line, const std::string& message) {
  if (line <= 0) return path + ": " + message;
  return path + ":" + std::to_string(line) + ": " + message;
}

}  // namespace tunnelsam

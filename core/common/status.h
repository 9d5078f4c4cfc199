// Error reporting for bad input: a Status carries a message that says what and where
// ("file:line: expected ... got ..."). Libraries never exit; apps print and return non-zero.
#pragma once

#include <optional>
#include <string>
#include <utility>

namespace tunnelsam {

class Status {
 public:
  Status() = default;
  static Status Ok() { return Status(); }
  static Status Error(std::string message) { return Status(std::move(message)); }

  bool ok() const { return !message_.has_value(); }
  const std::string& message() const {
    static const std::string kEmpty;
    return message_ ? *message_ : kEmpty;
  }
  // Prefixes context ("while reading dataset X: ...").
  Status WithContext(const std::string& context) const {
    return ok() ? *this : Status(context + ": " + *message_);
  }

 private:
  explicit Status(std::string m) : message_(std::move(m)) {}
  std::optional<std::string> message_;
};

// Returns the Status of expr from the calling function if it is an error.
#define TS_RETURN_IF_ERROR(expr)                                                      \
  do {                                                                                \
    if (::tunnelsam::Status ts_status_ = (expr); !ts_status_.ok()) return ts_status_; \
  } while (0)

// Formats "path:line: message" (line 0 omits the line).
std::string Where(const std::string& path, int line, const std::string& message);

}  // namespace tunnelsam

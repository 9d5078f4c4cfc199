// Internal helpers for reading YAML with file:line errors (yaml-cpp stays out of public
// headers of the other modules).
#pragma once

#include <yaml-cpp/yaml.h>

#include <set>
#include <string>
#include <vector>

#include "core/common/status.h"

namespace tunnelsam::yaml_util {

// Loads a YAML file; parse errors carry the line.
Status Load(const std::string& path, YAML::Node* root);

inline int Line(const YAML::Node& n) { return n.Mark().line + 1; }

// Reads scalar/sequence values with type checks.
Status GetDouble(const std::string& path, const YAML::Node& n, const std::string& key, double* out,
                 bool required = true);
Status GetInt(const std::string& path, const YAML::Node& n, const std::string& key, int* out,
              bool required = true);
Status GetString(const std::string& path, const YAML::Node& n, const std::string& key,
                 std::string* out, bool required = true);
Status GetDoubles(const std::string& path, const YAML::Node& n, const std::string& key,
                  std::vector<double>* out, bool required = true);
// 4x4 matrix as a list of 4 rows of 4 numbers.
Status GetMatrix4(const std::string& path, const YAML::Node& n, const std::string& key,
                  double out[16], bool* present);

// Runs body(); a yaml-cpp exception escaping it (a structure the explicit checks did not
// anticipate, e.g. a mapping where a list of names was expected) becomes an error naming
// the file and line instead of an abort.
template <class F>
Status Guard(const std::string& path, F&& body) {
  try {
    return body();
  } catch (const YAML::Exception& e) {
    return Status::Error(Where(path, e.mark.line + 1, "malformed YAML: " + e.msg));
  }
}

void WarnUnknownKeys(const std::string& path, const YAML::Node& map,
                     const std::set<std::string>& known, std::vector<std::string>* warnings);

}  // namespace tunnelsam::yaml_util

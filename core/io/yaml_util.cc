#include "core/io/yaml_util.h"

#include <cmath>
#include <fstream>

namespace tunnelsam::yaml_util {

Status Load(const std::string& path, YAML::Node* root) {
  std::ifstream f(path);
  if (!f) return Status::Error(path + ": cannot open (missing or unreadable)");
  try {
    *root = YAML::LoadFile(path);
  } catch (const YAML::Exception& e) {
    return Status::Error(Where(path, e.mark.line + 1, "YAML parse error: " + e.msg));
  }
  if (!root->IsMap()) return Status::Error(path + ": expected a YAML mapping at the top level");
  return Status::Ok();
}

namespace {
Status Missing(const std::string& path, const YAML::Node& n, const std::string& key) {
  return Status::Error(Where(path, Line(n), "missing required key '" + key + "'"));
}
}  // namespace

Status GetDouble(const std::string& path, const YAML::Node& n, const std::string& key, double* out,
                 bool required) {
  const YAML::Node v = n[key];
  if (!v) return required ? Missing(path, n, key) : Status::Ok();
  try {
    *out = v.as<double>();
  } catch (const YAML::Exception&) {
    return Status::Error(Where(path, Line(v), "'" + key + "': expected a number"));
  }
  if (!std::isfinite(*out)) {
    return Status::Error(Where(path, Line(v), "'" + key + "': NaN/inf not allowed"));
  }
  return Status::Ok();
}

Status GetInt(const std::string& path, const YAML::Node& n, const std::string& key, int* out,
              bool required) {
  const YAML::Node v = n[key];
  if (!v) return required ? Missing(path, n, key) : Status::Ok();
  try {
    *out = v.as<int>();
  } catch (const YAML::Exception&) {
    return Status::Error(Where(path, Line(v), "'" + key + "': expected an integer"));
  }
  return Status::Ok();
}

Status GetString(const std::string& path, const YAML::Node& n, const std::string& key,
                 std::string* out, bool required) {
  const YAML::Node v = n[key];
  if (!v) return required ? Missing(path, n, key) : Status::Ok();
  if (!v.IsScalar()) return Status::Error(Where(path, Line(v), "'" + key + "': expected a string"));
  *out = v.as<std::string>();
  return Status::Ok();
}

Status GetDoubles(const std::string& path, const YAML::Node& n, const std::string& key,
                  std::vector<double>* out, bool required) {
  const YAML::Node v = n[key];
  out->clear();
  if (!v) return required ? Missing(path, n, key) : Status::Ok();
  if (!v.IsSequence()) {
    return Status::Error(Where(path, Line(v), "'" + key + "': expected a list of numbers"));
  }
  for (const YAML::Node& e : v) {
    double d;
    try {
      d = e.as<double>();
    } catch (const YAML::Exception&) {
      return Status::Error(Where(path, Line(e), "'" + key + "': expected a number"));
    }
    if (!std::isfinite(d)) {
      return Status::Error(Where(path, Line(e), "'" + key + "': NaN/inf not allowed"));
    }
    out->push_back(d);
  }
  return Status::Ok();
}

Status GetMatrix4(const std::string& path, const YAML::Node& n, const std::string& key,
                  double out[16], bool* present) {
  const YAML::Node v = n[key];
  *present = static_cast<bool>(v);
  if (!v) return Status::Ok();
  if (!v.IsSequence() || v.size() != 4) {
    return Status::Error(Where(path, Line(v), "'" + key + "': expected 4 rows of 4 numbers"));
  }
  for (int r = 0; r < 4; ++r) {
    const YAML::Node row = v[r];
    if (!row.IsSequence() || row.size() != 4) {
      return Status::Error(Where(path, Line(row), "'" + key + "': expected 4 rows of 4 numbers"));
    }
    for (int c = 0; c < 4; ++c) {
      try {
        out[4 * r + c] = row[c].as<double>();
      } catch (const YAML::Exception&) {
        return Status::Error(Where(path, Line(row[c]), "'" + key + "': expected a number"));
      }
      if (!std::isfinite(out[4 * r + c])) {
        return Status::Error(Where(path, Line(row[c]), "'" + key + "': NaN/inf not allowed"));
      }
    }
  }
  return Status::Ok();
}

void WarnUnknownKeys(const std::string& path, const YAML::Node& map,
                     const std::set<std::string>& known, std::vector<std::string>* warnings) {
  if (!warnings || !map.IsMap()) return;
  for (const auto& kv : map) {
    const std::string k = kv.first.as<std::string>();
    if (!known.count(k)) {
      warnings->push_back(Where(path, Line(kv.first), "unknown key '" + k + "' ignored"));
    }
  }
}

}  // namespace tunnelsam::yaml_util

// YAML <-> config structs for the CLI (YAML is read only in apps/). Unknown keys, wrong
// types and invalid values are errors naming file and line; the effective configuration
// is written back with each field's comment.
#pragma once

#include <yaml-cpp/yaml.h>

#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "core/common/status.h"

namespace tunnelsam::app {

class YamlConfigReader {
 public:
  YamlConfigReader(std::string path, YAML::Node node, std::string prefix = "")
      : path_(std::move(path)), node_(std::move(node)), prefix_(std::move(prefix)) {}

  template <class T>
  void operator()(const char* key, T& field, const char* /*doc*/) {
    seen_.insert(key);
    if (!status_.ok() || !node_ || !node_[key]) return;
    const YAML::Node v = node_[key];
    try {
      if constexpr (std::is_same_v<T, bool>) {
        field = v.as<bool>();
      } else {
        if (!v.IsScalar()) throw YAML::Exception(v.Mark(), "not a scalar");
        field = v.as<T>();
      }
    } catch (const YAML::Exception&) {
      status_ =
          Status::Error(Where(path_, v.Mark().line + 1,
                              "'" + prefix_ + key + "': expected " + TypeName<T>() + ", got '" +
                                  (v.IsScalar() ? v.Scalar() : "a non-scalar") + "'"));
    }
  }

  template <class S>
  void Section(const char* key, S& section) {
    seen_.insert(key);
    if (!status_.ok() || !node_ || !node_[key]) return;
    const YAML::Node sub = node_[key];
    if (!sub.IsMap()) {
      status_ = Status::Error(
          Where(path_, sub.Mark().line + 1, "'" + prefix_ + key + "' must be a mapping"));
      return;
    }
    YamlConfigReader r(path_, sub, prefix_ + key + ".");
    section.Visit(r);
    if (r.status_.ok()) r.CheckUnknown();
    status_ = r.status_;
  }

  void CheckUnknown() {
    if (!status_.ok() || !node_ || !node_.IsMap()) return;
    for (const auto& kv : node_) {
      const std::string k = kv.first.as<std::string>();
      if (!seen_.count(k)) {
        std::ostringstream known;
        for (const auto& s : seen_) known << (known.tellp() ? ", " : "") << s;
        status_ =
            Status::Error(Where(path_, kv.first.Mark().line + 1,
                                "unknown key '" + prefix_ + k + "' (known: " + known.str() + ")"));
        return;
      }
    }
  }
  const Status& status() const { return status_; }

 private:
  template <class T>
  static const char* TypeName() {
    if constexpr (std::is_same_v<T, bool>)
      return "true/false";
    else if constexpr (std::is_integral_v<T>)
      return "an integer";
    else if constexpr (std::is_floating_point_v<T>)
      return "a number";
    else
      return "a string";
  }
  std::string path_;
  YAML::Node node_;
  std::string prefix_;
  std::set<std::string> seen_;
  Status status_;
};

class YamlConfigWriter {
 public:
  explicit YamlConfigWriter(int indent = 0) : indent_(indent) { os_.precision(12); }
  template <class T>
  void operator()(const char* key, T& field, const char* doc) {
    os_ << std::string(indent_, ' ') << key << ": ";
    if constexpr (std::is_same_v<T, bool>)
      os_ << (field ? "true" : "false");
    else if constexpr (std::is_same_v<T, std::string>)
      os_ << '"' << field << '"';
    else
      os_ << field;
    os_ << "  # " << doc << "\n";
  }
  template <class S>
  void Section(const char* key, S& section) {
    os_ << std::string(indent_, ' ') << key << ":\n";
    YamlConfigWriter w(indent_ + 2);
    section.Visit(w);
    os_ << w.os_.str();
  }
  std::string str() const { return os_.str(); }

 private:
  int indent_;
  std::ostringstream os_;
};

// Reads `path` over the values in *config and validates the result (C: a struct of
// sections with Visit and IsValid, e.g. app::Config).
template <class C>
Status LoadConfigFile(const std::string& path, C* config) {
  std::ifstream f(path);
  if (!f) return Status::Error(path + ": cannot open config (missing or unreadable)");
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::Exception& e) {
    return Status::Error(Where(path, e.mark.line + 1, "YAML parse error: " + e.msg));
  }
  if (root.IsNull()) return Status::Ok();  // empty file: defaults
  if (!root.IsMap()) return Status::Error(path + ": config must be a YAML mapping");
  C c = *config;
  try {
    YamlConfigReader r(path, root);
    c.Visit(r);
    r.CheckUnknown();
    TS_RETURN_IF_ERROR(r.status());
  } catch (const YAML::Exception& e) {
    return Status::Error(Where(path, e.mark.line + 1, "malformed YAML: " + e.msg));
  }
  std::string why;
  if (!c.IsValid(&why)) return Status::Error(path + ": invalid configuration: " + why);
  *config = c;
  return Status::Ok();
}

// The configuration as YAML, each field with its comment (readable by LoadConfigFile).
template <class C>
std::string ConfigYaml(const C& config) {
  C c = config;
  YamlConfigWriter w;
  c.Visit(w);
  return w.str();
}

struct Config;
// The whole CLI configuration (apps/app_config.h).
Status LoadConfig(const std::string& path, Config* config);
std::string ConfigToYaml(const Config& config);

}  // namespace tunnelsam::app

#include "apps/config_yaml.h"

#include <fstream>

namespace tunnelsam::app {

Status LoadConfig(const std::string& path, Config* config) {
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
  Config c = *config;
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

std::string ConfigToYaml(const Config& config) {
  Config c = config;
  YamlConfigWriter w;
  c.Visit(w);
  return w.str();
}

}  // namespace tunnelsam::app

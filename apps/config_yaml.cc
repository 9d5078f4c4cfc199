#include "apps/config_yaml.h"

#include "apps/app_config.h"

namespace tunnelsam::app {

Status LoadConfig(const std::string& path, Config* config) { return LoadConfigFile(path, config); }

std::string ConfigToYaml(const Config& config) { return ConfigYaml(config); }

}  // namespace tunnelsam::app

// The whole run configuration of the CLI: one section per module.
#pragma once

#include <string>

#include "core/config/config.h"
#include "core/map/knot_chain.h"
#include "datasets/simulator.h"

namespace tunnelsam::app {

struct Config {
  MapConfig map;         // generalized-cylinder map geometry
  InfoConfig info;       // dataset inspection
  SimulationConfig sim;  // synthetic flights

  bool IsValid(std::string* why) const {
    return map.IsValid(why) && info.IsValid(why) && sim.IsValid(why);
  }
  template <class V>
  void Visit(V& v) {
    v.Section("map", map);
    v.Section("info", info);
    v.Section("sim", sim);
  }
};

}  // namespace tunnelsam::app

// Configuration of core-level commands. Every config struct in tunnelsam has in-class
// defaults, one comment per field, IsValid(), and Visit(v) exposing its fields so apps/ can
// read YAML into it (rejecting unknown keys) and print the effective configuration without
// the libraries knowing about YAML. apps/app_config.h aggregates the sections.
#pragma once

#include <string>

#include "core/map/knot_chain.h"

namespace tunnelsam {

// Dataset inspection (`tunnelsam info`).
struct InfoConfig {
  double gap_factor = 3.0;  // an interval longer than this times the median is a gap
  int max_gaps_listed = 3;  // gaps listed per stream
  bool IsValid(std::string* why) const {
    if (!(gap_factor > 1)) {
      if (why) *why = "info.gap_factor must be > 1";
      return false;
    }
    if (max_gaps_listed < 0) {
      if (why) *why = "info.max_gaps_listed must be >= 0";
      return false;
    }
    return true;
  }
  template <class V>
  void Visit(V& v) {
    v("gap_factor", gap_factor, "interval longer than gap_factor x median dt counts as a gap");
    v("max_gaps_listed", max_gaps_listed, "largest gaps listed per stream");
  }
};

}  // namespace tunnelsam

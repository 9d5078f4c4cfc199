// Grows the world map from per-scan knot fits (issue 6's map initialisation and extension):
// a scan's fitted knots (lidar frame) are moved to W with the scan's pose and made a chain of
// their own; the first scan's chain becomes the map, later scans extend it at either end
// with knots re-sampled from their chain at one chord beyond the map's end (so the map keeps
// its own spacing). A candidate is accepted only if it continues the map smoothly (tangent
// and radius jumps below the limits) — a scan's chain that disagrees with the map near the
// end adds nothing; one that begins a little beyond the map's end is bridged. A new knot's tangent
// is the scan chain's chord over one chord length around it: positions are accurate everywhere, but
// the fitted tangents next to the sensor are weak (a VLP-16 sees only the side walls there) and
// would bend the map. Knots the map has are not changed here (the smoother moves them).
#pragma once

#include <string>

#include "core/common/status.h"
#include "core/geometry/se3.h"
#include "core/map/knot_chain.h"
#include "frontends/lidar/knot_fitter.h"

namespace tunnelsam {

struct MapBuilderConfig {
  double max_tangent_jump_deg = 10;  // between the map's end tangent and a new knot's
  double max_radius_jump = 0.1;      // relative
  double max_end_offset = 0.15;      // the scan chain must pass this close to the map's end [m]
  double max_range = 5.0;            // new knots only this close to the sensor [m]: far knots are a
                                     // scan's least accurate, and the robot will get closer
  int max_new_knots_per_scan = 8;    // per end
  // A scan's chain that begins this far at most beyond the map's end (along the map's end
  // tangent) is joined to it by knots across the gap; 0: only chains that overlap the end.
  // 10 m since session 34 (2 m before): after a lidar dropout at cruise the first scan's
  // chain begins ~(speed x dropout - range) beyond the map's end, and an unbridged map never
  // grows again (2.5 s at 4.4 m/s: 3 m; the estimate then flew on the IMU alone for 30 s).
  double max_bridge = 10.0;  // [m]

  bool IsValid(std::string* why) const;
  template <class V>
  void Visit(V& v) {
    v("max_tangent_jump_deg", max_tangent_jump_deg, "accept a new knot below this jump [deg]");
    v("max_radius_jump", max_radius_jump, "accept a new knot below this relative radius jump");
    v("max_end_offset", max_end_offset, "scan chain distance from the map's end knot [m]");
    v("max_range", max_range, "new knots only this close to the sensor [m]");
    v("max_new_knots_per_scan", max_new_knots_per_scan, "new knots per end and scan");
    v("max_bridge", max_bridge, "join a scan chain beginning this far beyond the map's end [m]");
  }
};

struct MapUpdate {
  int added_front = 0, added_back = 0;
  int bridged = 0;  // of the added knots, those placed across a gap before the scan's chain
  bool initialised = false;
  std::string skipped;  // why nothing was added, if so
};

// Adds to `map` (world frame) what the scan's knots (lidar frame, T_W_L the scan pose) show
// beyond its ends. An empty map is initialised from the scan's chain.
Status ExtendMap(const KnotFitResult& fit, const Pose& T_W_L, const MapBuilderConfig& config,
                 KnotChain* map, MapUpdate* update);

}  // namespace tunnelsam

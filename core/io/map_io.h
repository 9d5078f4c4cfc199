// Map files (DATASET_FORMAT.md "Map schema"): map.yaml / JSON knots, and the tunnel mesh
// as PLY.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/map/knot_chain.h"

namespace tunnelsam {

struct MapKnotRecord {
  double s = 0;
  Knot knot;
  std::optional<std::vector<double>> covariance;  // 7x7 row-major [position, tangent, radius]
};

struct MapFile {
  std::string frame = "W";
  double spacing = 0.5;
  std::vector<MapKnotRecord> knots;
};

Status ReadMapYaml(const std::string& path, MapFile* out);
Status WriteMapYaml(const std::string& path, const MapFile& map);
std::string MapToJson(const MapFile& map, int indent = 2);
MapFile MapFromChain(const KnotChain& chain, const std::string& frame = "W");
// Builds a chain (ids from 0) from a map file; `config.chord` is taken from `spacing`.
Status ChainFromMap(const MapFile& map, MapConfig config, KnotChain* chain);

Status WriteMeshPly(const std::string& path, const TriangleMesh& mesh);

}  // namespace tunnelsam

#include "core/io/map_io.h"

#include <fstream>
#include <nlohmann/json.hpp>

#include "core/io/yaml_util.h"

namespace tunnelsam {
using namespace yaml_util;

Status ReadMapYaml(const std::string& path, MapFile* out) {
  return yaml_util::Guard(path, [&]() -> Status {
    YAML::Node root;
    TS_RETURN_IF_ERROR(Load(path, &root));
    MapFile m;
    TS_RETURN_IF_ERROR(GetString(path, root, "frame", &m.frame, false));
    TS_RETURN_IF_ERROR(GetDouble(path, root, "spacing", &m.spacing));
    if (!(m.spacing > 0))
      return Status::Error(Where(path, Line(root["spacing"]), "spacing must be > 0"));
    const YAML::Node ks = root["knots"];
    if (!ks || !ks.IsSequence()) {
      return Status::Error(Where(path, Line(root), "missing 'knots' list"));
    }
    for (const YAML::Node& k : ks) {
      MapKnotRecord r;
      std::vector<double> pos, tan, cov;
      TS_RETURN_IF_ERROR(GetDouble(path, k, "s", &r.s, false));
      TS_RETURN_IF_ERROR(GetDoubles(path, k, "position", &pos));
      TS_RETURN_IF_ERROR(GetDoubles(path, k, "tangent", &tan));
      TS_RETURN_IF_ERROR(GetDouble(path, k, "radius", &r.knot.rho));
      TS_RETURN_IF_ERROR(GetDoubles(path, k, "covariance", &cov, false));
      if (pos.size() != 3 || tan.size() != 3) {
        return Status::Error(Where(path, Line(k), "position and tangent need 3 values"));
      }
      r.knot.r = Eigen::Vector3d(pos[0], pos[1], pos[2]);
      r.knot.t = Eigen::Vector3d(tan[0], tan[1], tan[2]);
      const double n = r.knot.t.norm();
      if (std::abs(n - 1) > 1e-3) {
        return Status::Error(Where(path, Line(k["tangent"]), "tangent is not a unit vector"));
      }
      r.knot.t /= n;
      if (!(r.knot.rho > 0))
        return Status::Error(Where(path, Line(k["radius"]), "radius must be > 0"));
      if (!cov.empty()) {
        if (cov.size() != 49) {
          return Status::Error(
              Where(path, Line(k["covariance"]), "covariance needs 49 values (7x7)"));
        }
        r.covariance = cov;
      }
      m.knots.push_back(r);
    }
    *out = std::move(m);
    return Status::Ok();
  });
}

Status WriteMapYaml(const std::string& path, const MapFile& m) {
  std::ofstream o(path);
  if (!o) return Status::Error(path + ": cannot open for writing");
  o.precision(12);
  o << "frame: " << m.frame << "\nspacing: " << m.spacing << "\nknots:\n";
  for (const MapKnotRecord& r : m.knots) {
    const Knot& k = r.knot;
    o << "  - s: " << r.s << "\n    position: [" << k.r.x() << ", " << k.r.y() << ", " << k.r.z()
      << "]\n    tangent: [" << k.t.x() << ", " << k.t.y() << ", " << k.t.z()
      << "]\n    radius: " << k.rho << "\n";
    if (r.covariance) {
      o << "    covariance: [";
      for (size_t i = 0; i < r.covariance->size(); ++i) o << (i ? ", " : "") << (*r.covariance)[i];
      o << "]\n";
    }
  }
  return o ? Status::Ok() : Status::Error(path + ": write failed");
}

std::string MapToJson(const MapFile& m, int indent) {
  nlohmann::json j;
  j["frame"] = m.frame;
  j["spacing"] = m.spacing;
  j["knots"] = nlohmann::json::array();
  for (const MapKnotRecord& r : m.knots) {
    nlohmann::json k;
    k["s"] = r.s;
    k["position"] = {r.knot.r.x(), r.knot.r.y(), r.knot.r.z()};
    k["tangent"] = {r.knot.t.x(), r.knot.t.y(), r.knot.t.z()};
    k["radius"] = r.knot.rho;
    if (r.covariance) k["covariance"] = *r.covariance;
    j["knots"].push_back(k);
  }
  return j.dump(indent);
}

MapFile MapFromChain(const KnotChain& chain, const std::string& frame) {
  MapFile m;
  m.frame = frame;
  m.spacing = chain.chord();
  for (int id = chain.front_id(); id <= chain.back_id() && !chain.empty(); ++id) {
    MapKnotRecord r;
    r.knot = chain.knot(id);
    r.s = chain.ArcLength(id);
    m.knots.push_back(r);
  }
  return m;
}

Status ChainFromMap(const MapFile& map, MapConfig config, KnotChain* chain) {
  config.chord = map.spacing;
  KnotChain c(config);
  for (size_t i = 0; i < map.knots.size(); ++i) {
    if (Status st = c.PushBack(map.knots[i].knot); !st.ok()) {
      return Status::Error("knot " + std::to_string(i) + ": " + st.message());
    }
  }
  *chain = std::move(c);
  return Status::Ok();
}

Status WriteMeshPly(const std::string& path, const TriangleMesh& mesh) {
  std::ofstream o(path);
  if (!o) return Status::Error(path + ": cannot open for writing");
  o << "ply\nformat ascii 1.0\nelement vertex " << mesh.vertices.size()
    << "\nproperty float x\nproperty float y\nproperty float z\nelement face " << mesh.faces.size()
    << "\nproperty list uchar int vertex_indices\nend_header\n";
  for (const auto& v : mesh.vertices) o << v.x() << ' ' << v.y() << ' ' << v.z() << '\n';
  for (const auto& f : mesh.faces) o << "3 " << f.x() << ' ' << f.y() << ' ' << f.z() << '\n';
  return o ? Status::Ok() : Status::Error(path + ": write failed");
}

}  // namespace tunnelsam

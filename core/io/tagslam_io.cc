#include "core/io/tagslam_io.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <set>

#include "core/geometry/so3.h"
#include "core/io/csv.h"
#include "core/io/yaml_util.h"

namespace tunnelsam {

using yaml_util::GetDouble;
using yaml_util::GetDoubles;
using yaml_util::GetString;
using yaml_util::Line;

namespace {

Status ReadVector3(const std::string& path, const YAML::Node& n, const std::string& what,
                   Eigen::Vector3d* v) {
  if (!n || !n.IsMap()) {
    return Status::Error(Where(path, Line(n), what + ": expected a map with x, y, z"));
  }
  for (int i = 0; i < 3; ++i) {
    const std::string k(1, "xyz"[i]);
    TS_RETURN_IF_ERROR(GetDouble(path, n, k, &(*v)[i]));
  }
  if (!v->allFinite()) return Status::Error(Where(path, Line(n), what + ": not finite"));
  return Status::Ok();
}

// `position` and `rotation` (a rotation vector) of a TagSLAM pose. A finite rotation vector
// whose norm overflows (1e308) would give a NaN quaternion: an error here, not an abort in
// Ceres' manifold check later.
Status ReadPositionRotation(const std::string& path, const YAML::Node& n, const std::string& what,
                            Pose* T) {
  Eigen::Vector3d p, r;
  TS_RETURN_IF_ERROR(ReadVector3(path, n["position"], what + ".position", &p));
  TS_RETURN_IF_ERROR(ReadVector3(path, n["rotation"], what + ".rotation", &r));
  const Eigen::Quaterniond q = so3::ExpQuat<double>(r);
  if (!q.coeffs().allFinite() || !std::isfinite(r.squaredNorm())) {
    return Status::Error(
        Where(path, Line(n["rotation"]), what + ".rotation: not a usable rotation vector"));
  }
  *T = Pose(q, p);
  return Status::Ok();
}

// TagSLAM's `pose: {position, rotation, R}`.
Status ReadPose(const std::string& path, const YAML::Node& n, const std::string& what,
                TagslamPose* out) {
  TS_RETURN_IF_ERROR(ReadPositionRotation(path, n, what, &out->T));
  if (n["R"]) {
    std::vector<double> R;
    TS_RETURN_IF_ERROR(GetDoubles(path, n, "R", &R));
    if (R.size() != 36) {
      return Status::Error(Where(path, Line(n["R"]), what + ".R: expected 36 numbers (6x6)"));
    }
    for (int c = 0; c < 6; ++c) {
      for (int r6 = 0; r6 < 6; ++r6) out->sqrt_information(r6, c) = R[6 * c + r6];  // col-major
    }
    if (!out->sqrt_information.allFinite()) {
      return Status::Error(Where(path, Line(n["R"]), what + ".R: not finite"));
    }
  }
  return Status::Ok();
}

// A `pose:` with position/rotation and optional position_noise/rotation_noise maps.
Status ReadPosePrior(const std::string& path, const YAML::Node& n, const std::string& what,
                     TagslamPosePrior* out, std::vector<std::string>* warnings) {
  TS_RETURN_IF_ERROR(ReadPositionRotation(path, n, what, &out->T));
  if (n["position_noise"]) {
    TS_RETURN_IF_ERROR(
        ReadVector3(path, n["position_noise"], what + ".position_noise", &out->position_noise));
  }
  if (n["rotation_noise"]) {
    TS_RETURN_IF_ERROR(
        ReadVector3(path, n["rotation_noise"], what + ".rotation_noise", &out->rotation_noise));
  }
  if ((out->position_noise.array() < 0).any() || (out->rotation_noise.array() < 0).any()) {
    return Status::Error(Where(path, Line(n), what + ": noise must be >= 0"));
  }
  yaml_util::WarnUnknownKeys(path, n, {"position", "rotation", "position_noise", "rotation_noise"},
                             warnings);
  return Status::Ok();
}

Status GetInts(const std::string& path, const YAML::Node& n, const std::string& key,
               std::vector<int>* out) {
  std::vector<double> v;
  TS_RETURN_IF_ERROR(GetDoubles(path, n, key, &v));
  out->clear();
  for (double x : v) {
    if (x != std::floor(x)) {
      return Status::Error(Where(path, Line(n[key]), key + ": expected integers"));
    }
    out->push_back(static_cast<int>(x));
  }
  return Status::Ok();
}

Status GetVector3(const std::string& path, const YAML::Node& n, const std::string& key,
                  Eigen::Vector3d* out) {
  std::vector<double> v;
  TS_RETURN_IF_ERROR(GetDoubles(path, n, key, &v));
  if (v.size() != 3 || !Eigen::Vector3d(v[0], v[1], v[2]).allFinite()) {
    return Status::Error(Where(path, Line(n[key]), key + ": expected [x, y, z]"));
  }
  *out = Eigen::Vector3d(v[0], v[1], v[2]);
  return Status::Ok();
}

Status GetBool(const std::string& path, const YAML::Node& n, const std::string& key, bool* out) {
  if (!n[key]) return Status::Ok();
  try {
    *out = n[key].as<bool>();
  } catch (const YAML::Exception&) {
    return Status::Error(Where(path, Line(n[key]), key + ": expected true or false"));
  }
  return Status::Ok();
}

// A list of single-key maps (`- name: {...}`), TagSLAM's form for bodies and measurements.
template <class F>
Status ForEachNamed(const std::string& path, const YAML::Node& list, const std::string& what,
                    F&& f) {
  if (!list) return Status::Ok();
  if (!list.IsSequence()) return Status::Error(Where(path, Line(list), what + ": expected a list"));
  for (const YAML::Node& item : list) {
    if (!item.IsMap() || item.size() != 1) {
      return Status::Error(Where(path, Line(item), what + ": expected '- name: {...}'"));
    }
    const auto kv = *item.begin();
    if (!kv.second.IsMap()) {
      return Status::Error(Where(path, Line(kv.second), what + ": expected a map"));
    }
    TS_RETURN_IF_ERROR(f(kv.first.as<std::string>(), kv.second));
  }
  return Status::Ok();
}

Status ReadBody(const std::string& path, const std::string& name, const YAML::Node& n,
                TagslamBody* b, std::vector<std::string>* warnings) {
  b->name = name;
  TS_RETURN_IF_ERROR(GetBool(path, n, "is_static", &b->is_static));
  TS_RETURN_IF_ERROR(GetString(path, n, "type", &b->type, false));
  if (b->type != "simple" && b->type != "board") {
    return Status::Error(
        Where(path, Line(n["type"]), name + ": type '" + b->type + "' (expected simple or board)"));
  }
  TS_RETURN_IF_ERROR(GetDouble(path, n, "default_tag_size", &b->default_tag_size, false));
  TS_RETURN_IF_ERROR(
      yaml_util::GetInt(path, n, "max_hamming_distance", &b->max_hamming_distance, false));
  if (n["pose"]) {
    TagslamPosePrior p;
    TS_RETURN_IF_ERROR(ReadPosePrior(path, n["pose"], name + ".pose", &p, warnings));
    b->pose = p;
  }
  if (n["ignore_tags"]) TS_RETURN_IF_ERROR(GetInts(path, n, "ignore_tags", &b->ignore_tags));
  for (const char* k : {"override_tag_position_noise", "override_tag_rotation_noise",
                        "fake_odom_translation_noise", "fake_odom_rotation_noise"}) {
    if (!n[k]) continue;
    double v = 0;
    TS_RETURN_IF_ERROR(GetDouble(path, n, k, &v));
    if (!(v > 0)) return Status::Error(Where(path, Line(n[k]), name + ": " + k + " must be > 0"));
    const std::string key = k;
    (key == "override_tag_position_noise"   ? b->override_tag_position_noise
     : key == "override_tag_rotation_noise" ? b->override_tag_rotation_noise
     : key == "fake_odom_translation_noise" ? b->fake_odom_translation_noise
                                            : b->fake_odom_rotation_noise) = v;
  }
  TS_RETURN_IF_ERROR(GetString(path, n, "odom_topic", &b->odom_topic, false));
  TS_RETURN_IF_ERROR(GetString(path, n, "odom_frame_id", &b->odom_frame_id, false));
  if (n["T_body_odom"]) {
    TagslamPosePrior p;
    TS_RETURN_IF_ERROR(ReadPosePrior(path, n["T_body_odom"], name + ".T_body_odom", &p, warnings));
    b->T_body_odom = p.T;
  }
  for (const auto& kv : n) {
    const std::string k = kv.first.as<std::string>();
    if (k.rfind("odom_", 0) == 0 && k != "odom_topic" && k != "odom_frame_id") {
      double v = 0;
      TS_RETURN_IF_ERROR(GetDouble(path, n, k, &v));
      b->odom_parameters.emplace_back(k, v);
    }
  }
  if (n["tags"]) {
    if (!n["tags"].IsSequence()) {
      return Status::Error(Where(path, Line(n["tags"]), name + ".tags: expected a list"));
    }
    for (const YAML::Node& t : n["tags"]) {
      TagslamTag tag;
      TS_RETURN_IF_ERROR(yaml_util::GetInt(path, t, "id", &tag.id));
      TS_RETURN_IF_ERROR(GetDouble(path, t, "size", &tag.size, false));
      TS_RETURN_IF_ERROR(yaml_util::GetInt(path, t, "bits", &tag.bits, false));
      if (tag.id < 0 || !(tag.size >= 0)) {
        return Status::Error(Where(path, Line(t), name + ": tag id >= 0 and size >= 0"));
      }
      if (t["pose"]) {
        TagslamPosePrior p;
        TS_RETURN_IF_ERROR(ReadPosePrior(
            path, t["pose"], name + ".tag " + std::to_string(tag.id) + ".pose", &p, warnings));
        tag.pose = p;
      }
      yaml_util::WarnUnknownKeys(path, t, {"id", "bits", "size", "pose"}, warnings);
      b->tags.push_back(tag);
    }
  }
  if (n["board"]) {
    const YAML::Node bn = n["board"];
    TagslamBoard bd;
    TS_RETURN_IF_ERROR(yaml_util::GetInt(path, bn, "tag_start_id", &bd.tag_start_id));
    TS_RETURN_IF_ERROR(yaml_util::GetInt(path, bn, "tag_bits", &bd.tag_bits, false));
    TS_RETURN_IF_ERROR(yaml_util::GetInt(path, bn, "tag_rows", &bd.tag_rows));
    TS_RETURN_IF_ERROR(yaml_util::GetInt(path, bn, "tag_columns", &bd.tag_columns));
    TS_RETURN_IF_ERROR(GetDouble(path, bn, "tag_size", &bd.tag_size));
    TS_RETURN_IF_ERROR(GetDouble(path, bn, "tag_spacing", &bd.tag_spacing));
    TS_RETURN_IF_ERROR(GetDouble(path, bn, "tag_rotation_noise", &bd.tag_rotation_noise));
    TS_RETURN_IF_ERROR(GetDouble(path, bn, "tag_position_noise", &bd.tag_position_noise));
    if (bd.tag_rows < 1 || bd.tag_columns < 1 || !(bd.tag_size > 0) || !(bd.tag_spacing > 0)) {
      return Status::Error(Where(path, Line(bn), name + ".board: rows, columns >= 1, sizes > 0"));
    }
    b->board = bd;
  } else if (b->type == "board") {
    return Status::Error(Where(path, Line(n), name + ": type board without a board section"));
  }
  yaml_util::WarnUnknownKeys(path, n,
                             {"is_static",
                              "type",
                              "default_tag_size",
                              "max_hamming_distance",
                              "pose",
                              "ignore_tags",
                              "override_tag_position_noise",
                              "override_tag_rotation_noise",
                              "fake_odom_translation_noise",
                              "fake_odom_rotation_noise",
                              "odom_topic",
                              "odom_frame_id",
                              "odom_translation_noise",
                              "odom_rotation_noise",
                              "odom_acceleration",
                              "odom_angular_acceleration",
                              "odom_acceleration_noise_min",
                              "odom_acceleration_noise_max",
                              "odom_angular_acceleration_noise_min",
                              "odom_angular_acceleration_noise_max",
                              "tags",
                              "board",
                              "T_body_odom"},
                             warnings);
  return Status::Ok();
}

}  // namespace

Status ParseTimeNs(const std::string& text, int64_t* ns) {
  const size_t dot = text.find('.');
  const std::string sec = text.substr(0, dot);
  std::string frac = dot == std::string::npos ? "" : text.substr(dot + 1);
  auto digits = [](const std::string& s) {
    return !s.empty() && s.find_first_not_of("0123456789") == std::string::npos;
  };
  if (!digits(sec) || (!frac.empty() && !digits(frac)) || sec.size() > 11) {
    return Status::Error("time '" + text + "': expected seconds[.fraction]");
  }
  frac = (frac + "000000000").substr(0, 9);
  *ns = std::stoll(sec) * 1'000'000'000LL + std::stoll(frac);
  return Status::Ok();
}

namespace {

// A time given as "seconds.fraction" (string or number), to the nanosecond.
Status GetTime(const std::string& path, const YAML::Node& n, const std::string& key, int64_t* ns) {
  std::string t;
  TS_RETURN_IF_ERROR(GetString(path, n, key, &t));
  if (Status st = ParseTimeNs(t, ns); !st.ok()) {
    return Status::Error(Where(path, Line(n[key]), st.message()));
  }
  return Status::Ok();
}

}  // namespace

Status ReadTagslamConfig(const std::string& path, TagslamConfig* out,
                         std::vector<std::string>* warnings) {
  return yaml_util::Guard(path, [&]() -> Status {
    *out = TagslamConfig();
    YAML::Node root;
    TS_RETURN_IF_ERROR(yaml_util::Load(path, &root));
    if (!root.IsMap()) return Status::Error(Where(path, Line(root), "expected a map"));
    const YAML::Node p = root["tagslam_parameters"];
    if (p) {
      TS_RETURN_IF_ERROR(GetString(path, p, "optimizer_mode", &out->optimizer_mode, false));
      TS_RETURN_IF_ERROR(
          GetDouble(path, p, "minimum_viewing_angle", &out->minimum_viewing_angle, false));
      TS_RETURN_IF_ERROR(GetDouble(path, p, "pixel_noise", &out->pixel_noise, false));
      TS_RETURN_IF_ERROR(GetDouble(path, p, "max_subgraph_error", &out->max_subgraph_error, false));
      TS_RETURN_IF_ERROR(GetDouble(path, p, "subgraph_abs_prior_position_noise",
                                   &out->subgraph_abs_prior_position_noise, false));
      TS_RETURN_IF_ERROR(GetDouble(path, p, "subgraph_abs_prior_rotation_noise",
                                   &out->subgraph_abs_prior_rotation_noise, false));
      TS_RETURN_IF_ERROR(GetDouble(path, p, "minimum_tag_area", &out->minimum_tag_area, false));
      TS_RETURN_IF_ERROR(yaml_util::GetInt(path, p, "max_num_incremental_opt",
                                           &out->max_num_incremental_opt, false));
      TS_RETURN_IF_ERROR(GetBool(path, p, "use_approximate_sync", &out->use_approximate_sync));
      TS_RETURN_IF_ERROR(
          yaml_util::GetInt(path, p, "sync_queue_size", &out->sync_queue_size, false));
      if (out->sync_queue_size < 1) {
        return Status::Error(
            Where(path, Line(p["sync_queue_size"]), "sync_queue_size must be >= 1"));
      }
      TS_RETURN_IF_ERROR(GetBool(path, p, "amnesia", &out->amnesia));
      TS_RETURN_IF_ERROR(GetBool(path, p, "warn_unknown_tags", &out->warn_unknown_tags));
      if (!(out->pixel_noise > 0)) {
        return Status::Error(Where(path, Line(p["pixel_noise"]), "pixel_noise must be > 0"));
      }
      yaml_util::WarnUnknownKeys(
          path, p,
          {"optimizer_mode", "minimum_viewing_angle", "pixel_noise", "max_subgraph_error",
           "subgraph_abs_prior_position_noise", "subgraph_abs_prior_rotation_noise",
           "minimum_tag_area", "max_num_incremental_opt", "use_approximate_sync", "sync_queue_size",
           "amnesia", "warn_unknown_tags"},
          warnings);
    }
    if (const YAML::Node d = root["body_defaults"]) {
      TS_RETURN_IF_ERROR(
          GetDouble(path, d, "position_noise", &out->body_default_position_noise, false));
      TS_RETURN_IF_ERROR(
          GetDouble(path, d, "rotation_noise", &out->body_default_rotation_noise, false));
    }
    TS_RETURN_IF_ERROR(GetString(path, root, "default_body", &out->default_body, false));
    TS_RETURN_IF_ERROR(ForEachNamed(path, root["bodies"], "bodies",
                                    [&](const std::string& name, const YAML::Node& n) {
                                      TagslamBody b;
                                      TS_RETURN_IF_ERROR(ReadBody(path, name, n, &b, warnings));
                                      out->bodies.push_back(std::move(b));
                                      return Status::Ok();
                                    }));
    if (out->bodies.empty()) return Status::Error(Where(path, 1, "no bodies"));
    TS_RETURN_IF_ERROR(ForEachNamed(
        path, root["distance_measurements"], "distance_measurements",
        [&](const std::string& name, const YAML::Node& n) {
          TagslamDistance m;
          m.name = name;
          TS_RETURN_IF_ERROR(yaml_util::GetInt(path, n, "tag1", &m.tag1));
          TS_RETURN_IF_ERROR(yaml_util::GetInt(path, n, "tag2", &m.tag2));
          TS_RETURN_IF_ERROR(yaml_util::GetInt(path, n, "corner1", &m.corner1));
          TS_RETURN_IF_ERROR(yaml_util::GetInt(path, n, "corner2", &m.corner2));
          TS_RETURN_IF_ERROR(GetDouble(path, n, "distance", &m.distance));
          TS_RETURN_IF_ERROR(GetDouble(path, n, "noise", &m.noise));
          if (m.corner1 < 0 || m.corner1 > 3 || m.corner2 < 0 || m.corner2 > 3 || !(m.noise > 0)) {
            return Status::Error(Where(path, Line(n), name + ": corners 0..3, noise > 0"));
          }
          out->distances.push_back(m);
          return Status::Ok();
        }));
    TS_RETURN_IF_ERROR(ForEachNamed(
        path, root["coordinate_measurements"], "coordinate_measurements",
        [&](const std::string& name, const YAML::Node& n) {
          TagslamCoordinate m;
          m.name = name;
          TS_RETURN_IF_ERROR(yaml_util::GetInt(path, n, "tag", &m.tag));
          TS_RETURN_IF_ERROR(yaml_util::GetInt(path, n, "corner", &m.corner));
          TS_RETURN_IF_ERROR(GetDouble(path, n, "length", &m.length));
          TS_RETURN_IF_ERROR(GetDouble(path, n, "noise", &m.noise));
          TS_RETURN_IF_ERROR(GetVector3(path, n, "direction", &m.direction));
          if (m.corner < 0 || m.corner > 3 || !(m.noise > 0) || m.direction.norm() < 1e-9) {
            return Status::Error(
                Where(path, Line(n), name + ": corner 0..3, noise > 0, direction"));
          }
          m.direction.normalize();
          out->coordinates.push_back(m);
          return Status::Ok();
        }));
    TS_RETURN_IF_ERROR(ForEachNamed(
        path, root["plane_measurements"], "plane_measurements",
        [&](const std::string& name, const YAML::Node& n) {
          TagslamPlane m;
          m.name = name;
          TS_RETURN_IF_ERROR(GetInts(path, n, "tags", &m.tags));
          TS_RETURN_IF_ERROR(GetDouble(path, n, "distance", &m.distance));
          TS_RETURN_IF_ERROR(GetDouble(path, n, "noise", &m.noise));
          TS_RETURN_IF_ERROR(GetVector3(path, n, "direction", &m.direction));
          if (m.tags.empty() || !(m.noise > 0) || m.direction.norm() < 1e-9) {
            return Status::Error(Where(path, Line(n), name + ": tags, noise > 0, direction"));
          }
          m.direction.normalize();
          out->planes.push_back(m);
          return Status::Ok();
        }));
    if (const YAML::Node r = root["tag_id_remap"]) {
      if (!r.IsSequence()) return Status::Error(Where(path, Line(r), "tag_id_remap: a list"));
      for (const YAML::Node& e : r) {
        int id = -1;
        TS_RETURN_IF_ERROR(yaml_util::GetInt(path, e, "id", &id));
        if (!e["remaps"] || !e["remaps"].IsSequence()) {
          return Status::Error(Where(path, Line(e), "tag_id_remap: remaps list missing"));
        }
        for (const YAML::Node& m : e["remaps"]) {
          TagslamRemap rm;
          rm.id = id;
          TS_RETURN_IF_ERROR(yaml_util::GetInt(path, m, "remap_id", &rm.remap_id));
          TS_RETURN_IF_ERROR(GetString(path, m, "camera", &rm.camera, false));
          TS_RETURN_IF_ERROR(GetTime(path, m, "start_time", &rm.start_ns));
          TS_RETURN_IF_ERROR(GetTime(path, m, "end_time", &rm.end_ns));
          out->remaps.push_back(rm);
        }
      }
    }
    if (const YAML::Node q = root["squash"]) {
      if (!q.IsSequence()) return Status::Error(Where(path, Line(q), "squash: expected a list"));
      for (const YAML::Node& e : q) {
        TagslamSquash sq;
        TS_RETURN_IF_ERROR(GetTime(path, e, "time", &sq.t_ns));
        TS_RETURN_IF_ERROR(GetInts(path, e, "tags", &sq.tags));
        out->squash.push_back(sq);
      }
    }
    yaml_util::WarnUnknownKeys(
        path, root,
        {"tagslam_parameters", "body_defaults", "default_body", "bodies", "distance_measurements",
         "coordinate_measurements", "plane_measurements", "tag_id_remap", "squash"},
        warnings);
    return Status::Ok();
  });
}

Status ReadTagslamCameras(const std::string& path, std::vector<TagslamCamera>* out,
                          std::vector<std::string>* warnings) {
  std::vector<CameraCalibration> cams;
  TS_RETURN_IF_ERROR(ReadCameraChain(path, &cams, warnings));
  return yaml_util::Guard(path, [&]() -> Status {
    out->clear();
    YAML::Node root;
    TS_RETURN_IF_ERROR(yaml_util::Load(path, &root));
    for (const CameraCalibration& c : cams) {
      const YAML::Node n = root[c.name];
      TagslamCamera t;
      t.calibration = c;
      TS_RETURN_IF_ERROR(GetString(path, n, "rostopic", &t.rostopic, false));
      TS_RETURN_IF_ERROR(GetString(path, n, "tagtopic", &t.tagtopic, false));
      TS_RETURN_IF_ERROR(GetString(path, n, "rig_body", &t.rig_body, false));
      TS_RETURN_IF_ERROR(GetDouble(path, n, "wiggle_rotation", &t.wiggle_rotation, false));
      TS_RETURN_IF_ERROR(GetDouble(path, n, "wiggle_translation", &t.wiggle_translation, false));
      if (!(t.wiggle_rotation >= 0) || !(t.wiggle_translation >= 0)) {
        return Status::Error(Where(path, Line(n), c.name + ": wiggle sigmas must be >= 0"));
      }
      if (t.rig_body.empty()) {
        return Status::Error(Where(path, Line(n), c.name + ": rig_body missing"));
      }
      out->push_back(t);
    }
    return Status::Ok();
  });
}

Status ReadTagslamCameraPoses(const std::string& path, std::vector<TagslamCameraPose>* out,
                              std::vector<std::string>* warnings) {
  return yaml_util::Guard(path, [&]() -> Status {
    out->clear();
    YAML::Node root;
    TS_RETURN_IF_ERROR(yaml_util::Load(path, &root));
    if (!root.IsMap()) return Status::Error(Where(path, Line(root), "expected a map of cameras"));
    for (const auto& kv : root) {
      TagslamCameraPose cp;
      cp.camera = kv.first.as<std::string>();
      const YAML::Node n = kv.second;
      if (n.IsMap() && n["pose"]) {
        TagslamPose p;
        TS_RETURN_IF_ERROR(ReadPose(path, n["pose"], cp.camera + ".pose", &p));
        cp.T_rig_cam = p;
        yaml_util::WarnUnknownKeys(path, n["pose"], {"position", "rotation", "R"}, warnings);
      } else if (warnings) {
        warnings->push_back(Where(path, Line(n), cp.camera + ": no pose (to be calibrated)"));
      }
      out->push_back(cp);
    }
    return Status::Ok();
  });
}

Status WriteTagslamCameraPoses(const std::string& path,
                               const std::vector<TagslamCameraPose>& poses) {
  std::ofstream f(path);
  if (!f) return Status::Error(path + ": cannot write");
  f << std::setprecision(12);
  for (const TagslamCameraPose& cp : poses) {
    f << cp.camera << ":\n";
    if (!cp.T_rig_cam) continue;
    const Pose& T = cp.T_rig_cam->T;
    const Eigen::Vector3d r = so3::LogQuat(T.q);
    f << "  pose:\n    position:\n";
    for (int i = 0; i < 3; ++i)
      f << "      "
        << "xyz"[i] << ": " << T.p[i] << "\n";
    f << "    rotation:\n";
    for (int i = 0; i < 3; ++i)
      f << "      "
        << "xyz"[i] << ": " << r[i] << "\n";
    f << "    R: [";
    for (int c = 0; c < 6; ++c) {
      for (int r6 = 0; r6 < 6; ++r6) {
        f << cp.T_rig_cam->sqrt_information(r6, c) << (c == 5 && r6 == 5 ? "" : ", ");
      }
    }
    f << "]\n";
  }
  if (!f) return Status::Error(path + ": write failed");
  return Status::Ok();
}

Status LoadTagslamCase(const std::string& dir, TagSlamInputs* out) {
  namespace fs = std::filesystem;
  out->dir = dir;
  if (!fs::is_directory(dir)) return Status::Error(dir + ": not a directory");
  TS_RETURN_IF_ERROR(ReadTagslamConfig(dir + "/tagslam.yaml", &out->config));
  TS_RETURN_IF_ERROR(ReadTagslamCameras(dir + "/cameras.yaml", &out->cameras));
  const std::string poses = dir + "/camera_poses.yaml";
  if (fs::exists(poses)) TS_RETURN_IF_ERROR(ReadTagslamCameraPoses(poses, &out->camera_poses));
  std::string bag = dir + "/tag_detections.bag";
  // tagslam_test shares bags between cases through "symlink -> ../test_N/file" text files.
  if (std::ifstream link(bag + ".SYMLINK.txt");
      link && !fs::exists(bag) && !fs::exists(bag + ".bz2")) {
    std::string word, target;
    link >> word >> word >> target;
    if (target.empty()) return Status::Error(bag + ".SYMLINK.txt: expected 'symlink -> <path>'");
    bag = (fs::path(dir) / target).lexically_normal().string();
  }
  if (!fs::exists(bag)) bag += ".bz2";
  if (!fs::exists(bag)) return Status::Error(dir + ": no tag_detections.bag(.bz2)");
  return ReadRosBag(bag, &out->bag);
}

Status WriteTagSlamSolution(const std::string& path, const TagSlamSolution& s) {
  std::ofstream f(path);
  if (!f) return Status::Error(path + ": cannot open for writing");
  f.precision(15);
  f << "# kind,name,t_ns,px,py,pz,qx,qy,qz,qw\n";
  auto row = [&](const char* kind, const std::string& name, int64_t t, const Pose& T) {
    const Eigen::Quaterniond q = T.q.normalized();
    f << kind << ',' << name << ',' << t << ',' << T.p.x() << ',' << T.p.y() << ',' << T.p.z()
      << ',' << q.x() << ',' << q.y() << ',' << q.z() << ',' << q.w() << '\n';
  };
  for (const auto& [n, T] : s.static_bodies) row("static", n, 0, T);
  for (const auto& [n, m] : s.dynamic_bodies)
    for (const auto& [t, T] : m) row("dynamic", n, t, T);
  for (const auto& [id, T] : s.tags) row("tag", std::to_string(id), 0, T);
  for (const auto& [n, T] : s.cameras) row("camera", n, 0, T);
  for (const auto& [n, m] : s.camera_frames)
    for (const auto& [t, T] : m) row("camera_frame", n, t, T);
  return f ? Status::Ok() : Status::Error(path + ": write failed");
}

Status ReadTagSlamSolution(const std::string& path, TagSlamSolution* s) {
  *s = TagSlamSolution();
  std::vector<CsvRow> rows;
  TS_RETURN_IF_ERROR(ReadCsv(path, 10, &rows));
  for (const CsvRow& r : rows) {
    int64_t t = 0;
    double v[7];
    TS_RETURN_IF_ERROR(ParseInt64(path, r, 2, &t));
    for (int i = 0; i < 7; ++i) TS_RETURN_IF_ERROR(ParseDouble(path, r, 3 + i, &v[i]));
    const Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
    if (!(std::abs(q.norm() - 1) < 1e-6)) {
      return Status::Error(Where(path, r.line, "quaternion is not unit"));
    }
    const Pose T(q, Eigen::Vector3d(v[0], v[1], v[2]));
    const std::string& kind = r.fields[0];
    const std::string& name = r.fields[1];
    if (kind == "static") {
      s->static_bodies[name] = T;
    } else if (kind == "dynamic") {
      s->dynamic_bodies[name][t] = T;
    } else if (kind == "tag") {
      int64_t id = 0;
      CsvRow idrow{r.line, {name}};
      TS_RETURN_IF_ERROR(ParseInt64(path, idrow, 0, &id));
      s->tags[static_cast<int>(id)] = T;
    } else if (kind == "camera") {
      s->cameras[name] = T;
    } else if (kind == "camera_frame") {
      s->camera_frames[name][t] = T;
    } else {
      return Status::Error(Where(path, r.line, "unknown kind '" + kind + "'"));
    }
  }
  return Status::Ok();
}

Status SolutionFromReferenceBag(const BagContents& ref, const TagSlamInputs& in,
                                TagSlamSolution* out) {
  *out = TagSlamSolution();
  std::set<std::string> static_names, dynamic_names, camera_names;
  for (const TagslamBody& b : in.config.bodies)
    (b.is_static ? static_names : dynamic_names).insert(b.name);
  for (const TagslamCamera& c : in.cameras) camera_names.insert(c.calibration.name);
  const std::string prefix = "/tagslam/odom/body_";
  for (const BagOdometry& o : ref.odometry) {
    if (o.topic.rfind(prefix, 0) != 0) continue;
    out->dynamic_bodies[o.topic.substr(prefix.size())][o.stamp_ns] = o.pose;
  }
  // The final /tf: the last transform of each (parent, child) pair.
  for (const BagTransform& t : ref.transforms) {
    const std::string parent = t.frame_id.rfind('/', 0) == 0 ? t.frame_id.substr(1) : t.frame_id;
    const std::string child =
        t.child_frame_id.rfind('/', 0) == 0 ? t.child_frame_id.substr(1) : t.child_frame_id;
    if (child.rfind("tag_", 0) == 0) {
      try {
        out->tags[std::stoi(child.substr(4))] = t.T;
      } catch (const std::exception&) {
      }
    } else if (camera_names.count(child)) {
      out->cameras[child] = t.T;
    } else if (static_names.count(child)) {
      out->static_bodies[child] = t.T;
    }
  }
  if (out->dynamic_bodies.empty() && out->tags.empty()) {
    return Status::Error("reference bag has no /tagslam/odom/body_* and no tag transforms");
  }
  return Status::Ok();
}

}  // namespace tunnelsam

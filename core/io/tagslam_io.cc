#include "core/io/tagslam_io.h"

#include <cmath>
#include <fstream>
#include <iomanip>

#include "core/geometry/so3.h"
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

// TagSLAM's `pose: {position, rotation, R}`.
Status ReadPose(const std::string& path, const YAML::Node& n, const std::string& what,
                TagslamPose* out) {
  Eigen::Vector3d p, r;
  TS_RETURN_IF_ERROR(ReadVector3(path, n["position"], what + ".position", &p));
  TS_RETURN_IF_ERROR(ReadVector3(path, n["rotation"], what + ".rotation", &r));
  out->T = Pose(so3::ExpQuat<double>(r), p);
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

}  // namespace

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

}  // namespace tunnelsam

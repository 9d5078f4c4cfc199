#include "core/io/calibration.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/io/yaml_util.h"

namespace tunnelsam {
namespace fs = std::filesystem;
using namespace yaml_util;

Status CheckRigidTransform(const Eigen::Matrix4d& T, double tol) {
  if (!T.allFinite()) return Status::Error("transform has NaN/inf entries");
  const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
  const double orth = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (orth > tol) {
    return Status::Error(
        "rotation part is not orthonormal (max |R^T R - I| = " + std::to_string(orth) + ")");
  }
  if (R.determinant() < 0) return Status::Error("rotation part has determinant -1 (a reflection)");
  if ((T.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-9) {
    return Status::Error("last row is not [0 0 0 1]");
  }
  return Status::Ok();
}

namespace {

Status ReadTransform(const std::string& path, const YAML::Node& n, const std::string& key,
                     std::optional<Pose>* out) {
  double m[16];
  bool present = false;
  TS_RETURN_IF_ERROR(GetMatrix4(path, n, key, m, &present));
  if (!present) {
    out->reset();
    return Status::Ok();
  }
  const Eigen::Matrix4d T = Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(m);
  if (Status st = CheckRigidTransform(T, 1e-4); !st.ok()) {
    return Status::Error(Where(path, Line(n[key]), "'" + key + "': " + st.message()));
  }
  // Re-orthonormalise the rotation (files carry ~1e-6 rounding).
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(T.topLeftCorner<3, 3>(),
                                        Eigen::ComputeFullU | Eigen::ComputeFullV);
  *out = Pose(Eigen::Matrix3d(svd.matrixU() * svd.matrixV().transpose()),
              Eigen::Vector3d(T.topRightCorner<3, 1>()));
  return Status::Ok();
}

Status Positive(const std::string& path, const YAML::Node& n, const std::string& key, double v,
                bool allow_zero = false) {
  if (v > 0 || (allow_zero && v == 0)) return Status::Ok();
  return Status::Error(Where(
      path, Line(n[key] ? n[key] : n),
      "'" + key + "' must be " + (allow_zero ? ">= 0" : "> 0") + ", got " + std::to_string(v)));
}

void WriteMatrix(std::ostream& o, const std::string& indent, const Eigen::Matrix4d& T) {
  for (int r = 0; r < 4; ++r) {
    o << indent << "- [";
    for (int c = 0; c < 4; ++c) o << (c ? ", " : "") << T(r, c);
    o << "]\n";
  }
}

}  // namespace

Status ReadImuCalibration(const std::string& path, ImuCalibration* out,
                          std::vector<std::string>* warnings) {
  return yaml_util::Guard(path, [&]() -> Status {
    YAML::Node root;
    TS_RETURN_IF_ERROR(Load(path, &root));
    // Kalibr's imu.yaml is either flat or nested under imu0.
    YAML::Node n = root["imu0"] ? root["imu0"] : root;
    ImuCalibration c;
    TS_RETURN_IF_ERROR(
        GetDouble(path, n, "accelerometer_noise_density", &c.accelerometer_noise_density));
    TS_RETURN_IF_ERROR(
        GetDouble(path, n, "accelerometer_random_walk", &c.accelerometer_random_walk));
    TS_RETURN_IF_ERROR(GetDouble(path, n, "gyroscope_noise_density", &c.gyroscope_noise_density));
    TS_RETURN_IF_ERROR(GetDouble(path, n, "gyroscope_random_walk", &c.gyroscope_random_walk));
    TS_RETURN_IF_ERROR(GetDouble(path, n, "update_rate", &c.update_rate));
    TS_RETURN_IF_ERROR(GetString(path, n, "rostopic", &c.rostopic, false));
    TS_RETURN_IF_ERROR(
        Positive(path, n, "accelerometer_noise_density", c.accelerometer_noise_density));
    TS_RETURN_IF_ERROR(Positive(path, n, "gyroscope_noise_density", c.gyroscope_noise_density));
    TS_RETURN_IF_ERROR(
        Positive(path, n, "accelerometer_random_walk", c.accelerometer_random_walk, true));
    TS_RETURN_IF_ERROR(Positive(path, n, "gyroscope_random_walk", c.gyroscope_random_walk, true));
    TS_RETURN_IF_ERROR(Positive(path, n, "update_rate", c.update_rate));
    WarnUnknownKeys(
        path, n,
        {"accelerometer_noise_density", "accelerometer_random_walk", "gyroscope_noise_density",
         "gyroscope_random_walk", "update_rate", "rostopic", "model", "time_offset", "T_i_b"},
        warnings);
    *out = c;
    return Status::Ok();
  });
}

Status ReadCameraChain(const std::string& path, std::vector<CameraCalibration>* out,
                       std::vector<std::string>* warnings) {
  return yaml_util::Guard(path, [&]() -> Status {
    out->clear();
    YAML::Node root;
    TS_RETURN_IF_ERROR(Load(path, &root));
    const fs::path dir = fs::path(path).parent_path();
    std::vector<std::string> names;
    for (const auto& kv : root) names.push_back(kv.first.as<std::string>());
    std::sort(names.begin(), names.end(), [](const std::string& a, const std::string& b) {
      return a.size() != b.size() ? a.size() < b.size() : a < b;
    });
    for (const std::string& name : names) {
      const YAML::Node n = root[name];
      if (name.rfind("cam", 0) != 0 || !n.IsMap()) {
        if (warnings)
          warnings->push_back(Where(path, Line(n), "ignoring top-level key '" + name + "'"));
        continue;
      }
      CameraCalibration c;
      c.name = name;
      std::string cam_model = "pinhole", dist_name;
      TS_RETURN_IF_ERROR(GetString(path, n, "camera_model", &cam_model, false));
      if (cam_model != "pinhole") {
        return Status::Error(
            Where(path, Line(n["camera_model"]),
                  name + ": camera_model '" + cam_model +
                      "' is not supported (only pinhole with radtan/equidistant)"));
      }
      std::vector<double> intr, dist, res;
      TS_RETURN_IF_ERROR(GetDoubles(path, n, "intrinsics", &intr));
      TS_RETURN_IF_ERROR(GetString(path, n, "distortion_model", &dist_name));
      TS_RETURN_IF_ERROR(GetDoubles(path, n, "distortion_coeffs", &dist));
      TS_RETURN_IF_ERROR(GetDoubles(path, n, "resolution", &res));
      if (intr.size() != 4) {
        return Status::Error(
            Where(path, Line(n["intrinsics"]), name + ": intrinsics must be [fx, fy, cx, cy]"));
      }
      if (res.size() != 2) {
        return Status::Error(
            Where(path, Line(n["resolution"]), name + ": resolution must be [width, height]"));
      }
      DistortionModel dm;
      if (Status st = ParseDistortionModel(dist_name, &dm); !st.ok()) {
        return Status::Error(Where(path, Line(n["distortion_model"]), name + ": " + st.message()));
      }
      if (Status st =
              CameraModel::Create(dm, Eigen::Vector4d(intr[0], intr[1], intr[2], intr[3]), dist,
                                  static_cast<int>(res[0]), static_cast<int>(res[1]), &c.model);
          !st.ok()) {
        const std::string& m = st.message();
        const char* key = m.find("coefficient") != std::string::npos  ? "distortion_coeffs"
                          : m.find("resolution") != std::string::npos ? "resolution"
                                                                      : "intrinsics";
        return Status::Error(Where(path, Line(n[key]), name + ": " + m));
      }
      TS_RETURN_IF_ERROR(ReadTransform(path, n, "T_cam_imu", &c.T_cam_imu));
      TS_RETURN_IF_ERROR(GetDouble(path, n, "timeshift_cam_imu", &c.timeshift_cam_imu, false));
      std::string mask;
      TS_RETURN_IF_ERROR(GetString(path, n, "mask", &mask, false));
      if (!mask.empty()) {
        const fs::path mp = fs::path(mask).is_absolute() ? fs::path(mask) : dir / mask;
        if (!fs::exists(mp)) {
          return Status::Error(Where(path, Line(n["mask"]),
                                     name + ": mask file " + mp.string() + " does not exist"));
        }
        c.mask_path = mp.string();
      }
      WarnUnknownKeys(
          path, n,
          {"camera_model", "intrinsics", "distortion_model", "distortion_coeffs", "resolution",
           "T_cam_imu", "T_cn_cnm1", "timeshift_cam_imu", "rostopic", "cam_overlaps", "mask",
           "tagtopic", "rig_body", "wiggle_rotation", "wiggle_translation"},
          warnings);
      out->push_back(std::move(c));
    }
    if (out->empty()) return Status::Error(path + ": no camera entries (cam0, cam1, ...)");
    return Status::Ok();
  });
}

Status ReadLidarCalibration(const std::string& path, LidarCalibration* out,
                            std::vector<std::string>* warnings, const std::string& name) {
  return yaml_util::Guard(path, [&]() -> Status {
    YAML::Node root;
    TS_RETURN_IF_ERROR(Load(path, &root));
    if (!root[name]) {
      return Status::Error(Where(path, Line(root), "missing required key '" + name + "'"));
    }
    const YAML::Node n = root[name];
    LidarCalibration c;
    c.name = name;
    TS_RETURN_IF_ERROR(GetString(path, n, "model", &c.model, false));
    std::optional<Pose> T;
    TS_RETURN_IF_ERROR(ReadTransform(path, n, "T_lidar_imu", &T));
    if (!T)
      return Status::Error(Where(path, Line(n), "lidar0: missing required key 'T_lidar_imu'"));
    c.T_lidar_imu = *T;
    TS_RETURN_IF_ERROR(GetDouble(path, n, "range_noise_sigma", &c.range_noise_sigma, false));
    std::vector<double> ang;
    TS_RETURN_IF_ERROR(GetDoubles(path, n, "angular_noise_sigmas", &ang, false));
    if (!ang.empty()) {
      if (ang.size() != 2) {
        return Status::Error(Where(path, Line(n["angular_noise_sigmas"]),
                                   "angular_noise_sigmas must be [azimuth, elevation]"));
      }
      c.angular_noise_sigmas = Eigen::Vector2d(ang[0], ang[1]);
    }
    TS_RETURN_IF_ERROR(GetDouble(path, n, "min_range", &c.min_range, false));
    TS_RETURN_IF_ERROR(GetDouble(path, n, "max_range", &c.max_range, false));
    TS_RETURN_IF_ERROR(GetInt(path, n, "rings", &c.rings, false));
    TS_RETURN_IF_ERROR(GetDouble(path, n, "rate", &c.rate, false));
    TS_RETURN_IF_ERROR(Positive(path, n, "range_noise_sigma", c.range_noise_sigma, true));
    TS_RETURN_IF_ERROR(Positive(path, n, "max_range", c.max_range));
    TS_RETURN_IF_ERROR(Positive(path, n, "rate", c.rate));
    if (!(c.min_range >= 0 && c.min_range < c.max_range)) {
      return Status::Error(Where(path, Line(n), name + ": need 0 <= min_range < max_range"));
    }
    if (c.rings <= 0) return Status::Error(Where(path, Line(n), name + ": rings must be > 0"));
    WarnUnknownKeys(path, n,
                    {"model", "T_lidar_imu", "range_noise_sigma", "angular_noise_sigmas",
                     "min_range", "max_range", "rings", "rate", "rostopic"},
                    warnings);
    *out = c;
    return Status::Ok();
  });
}

Status ReadLidarCalibrations(const std::string& path, std::vector<LidarCalibration>* out,
                             std::vector<std::string>* warnings) {
  out->clear();
  YAML::Node root;
  TS_RETURN_IF_ERROR(Load(path, &root));
  for (int i = 0; root["lidar" + std::to_string(i)]; ++i) {
    LidarCalibration c;
    TS_RETURN_IF_ERROR(ReadLidarCalibration(path, &c, warnings, "lidar" + std::to_string(i)));
    out->push_back(c);
  }
  if (out->empty()) return Status::Error(Where(path, 1, "missing required key 'lidar0'"));
  return Status::Ok();
}

Status WriteImuCalibration(const std::string& path, const ImuCalibration& c) {
  std::ofstream o(path);
  if (!o) return Status::Error(path + ": cannot open for writing");
  o.precision(10);
  o << "# Kalibr imu.yaml (continuous-time noise densities)\n"
    << "accelerometer_noise_density: " << c.accelerometer_noise_density << "  # [m/s^2/sqrt(Hz)]\n"
    << "accelerometer_random_walk: " << c.accelerometer_random_walk << "  # [m/s^3/sqrt(Hz)]\n"
    << "gyroscope_noise_density: " << c.gyroscope_noise_density << "  # [rad/s/sqrt(Hz)]\n"
    << "gyroscope_random_walk: " << c.gyroscope_random_walk << "  # [rad/s^2/sqrt(Hz)]\n"
    << "update_rate: " << c.update_rate << "  # [Hz]\n";
  if (!c.rostopic.empty()) o << "rostopic: " << c.rostopic << "\n";
  return o ? Status::Ok() : Status::Error(path + ": write failed");
}

Status WriteCameraChain(const std::string& path, const std::vector<CameraCalibration>& cams) {
  std::ofstream o(path);
  if (!o) return Status::Error(path + ": cannot open for writing");
  o.precision(12);
  const fs::path dir = fs::path(path).parent_path();
  for (const CameraCalibration& c : cams) {
    const double* in = c.model.intrinsics();
    o << c.name << ":\n  camera_model: pinhole\n  intrinsics: [" << in[0] << ", " << in[1] << ", "
      << in[2] << ", " << in[3] << "]\n  distortion_model: " << DistortionModelName(c.model.model())
      << "\n  distortion_coeffs: [";
    const std::vector<double> d = c.model.DistortionCoefficients();
    for (size_t i = 0; i < d.size(); ++i) o << (i ? ", " : "") << d[i];
    o << "]\n  resolution: [" << c.model.width() << ", " << c.model.height() << "]\n";
    if (c.T_cam_imu) {
      o << "  T_cam_imu:\n";
      WriteMatrix(o, "  ", c.T_cam_imu->Matrix());
    }
    if (c.timeshift_cam_imu != 0) o << "  timeshift_cam_imu: " << c.timeshift_cam_imu << "\n";
    if (!c.mask_path.empty()) {
      const fs::path rel = fs::path(c.mask_path).lexically_relative(dir);
      const bool below = !rel.empty() && rel.native().rfind("..", 0) != 0;
      o << "  mask: " << (below ? rel.string() : c.mask_path) << "\n";
    }
  }
  return o ? Status::Ok() : Status::Error(path + ": write failed");
}

Status WriteLidarCalibrations(const std::string& path, const std::vector<LidarCalibration>& cs) {
  std::ofstream o(path);
  if (!o) return Status::Error(path + ": cannot open for writing");
  o.precision(12);
  for (size_t i = 0; i < cs.size(); ++i) {
    const LidarCalibration& c = cs[i];
    o << "lidar" << i << ":\n  model: " << c.model << "\n  T_lidar_imu:\n";
    WriteMatrix(o, "  ", c.T_lidar_imu.Matrix());
    o << "  range_noise_sigma: " << c.range_noise_sigma << "  # [m]\n"
      << "  angular_noise_sigmas: [" << c.angular_noise_sigmas.x() << ", "
      << c.angular_noise_sigmas.y() << "]  # azimuth, elevation [rad]\n"
      << "  min_range: " << c.min_range << "\n  max_range: " << c.max_range
      << "\n  rings: " << c.rings << "\n  rate: " << c.rate << "  # [Hz]\n";
  }
  return o ? Status::Ok() : Status::Error(path + ": write failed");
}

Status WriteLidarCalibration(const std::string& path, const LidarCalibration& c) {
  return WriteLidarCalibrations(path, {c});
}

}  // namespace tunnelsam

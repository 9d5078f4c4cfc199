// TagSLAM's camera files (issue 7; ../shared/docs/TAGSLAM.md): cameras.yaml (Kalibr-like
// intrinsics read by ReadCameraChain, plus TagSLAM's tagtopic, rig_body and the per-frame
// extrinsic "wiggle" sigmas) and camera_poses.yaml (T_rig_cam per camera with a 6x6
// square-root information matrix R). Poses in TagSLAM's YAML: position {x, y, z},
// rotation {x, y, z} as a rotation vector (axis * angle, rad), R column-major in GTSAM's
// Pose3 tangent order [rotation, translation].
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/geometry/se3.h"
#include "core/io/calibration.h"

namespace tunnelsam {

struct TagslamCamera {
  CameraCalibration calibration;  // name, model (intrinsics fixed in TagSLAM)
  std::string rostopic, tagtopic, rig_body;
  double wiggle_rotation = 0, wiggle_translation = 0;  // sigmas; <= 1e-5 means rigid
};

// A pose with its square-root information (6x6, [rotation, translation]); R all zero means
// "no information" (not given).
struct TagslamPose {
  Pose T;
  Eigen::Matrix<double, 6, 6> sqrt_information = Eigen::Matrix<double, 6, 6>::Zero();
};

struct TagslamCameraPose {
  std::string camera;
  std::optional<TagslamPose> T_rig_cam;  // absent: the extrinsic is to be calibrated
};

Status ReadTagslamCameras(const std::string& path, std::vector<TagslamCamera>* out,
                          std::vector<std::string>* warnings = nullptr);
Status ReadTagslamCameraPoses(const std::string& path, std::vector<TagslamCameraPose>* out,
                              std::vector<std::string>* warnings = nullptr);
Status WriteTagslamCameraPoses(const std::string& path,
                               const std::vector<TagslamCameraPose>& poses);

}  // namespace tunnelsam

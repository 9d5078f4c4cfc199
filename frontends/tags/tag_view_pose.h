// The pose of one tag in one camera from its four corners (issue 7; TagSLAM initialises
// every new value this way): the corners are unprojected through the camera model and
// OpenCV's IPPE (Collins & Bartoli 2014) returns both planar-pose solutions with their
// reprojection errors. From them come TagSLAM's measurement gates: the viewing angle
// (between the line of sight and the tag plane; 90 deg = head-on) and the pose ambiguity
// (error ratio of the best to the flipped solution; TagSLAM computes it with RPP's
// object-space error, Schweighofer & Pinz 2006, IPPE's two solutions are the same two minima).
#pragma once

#include <Eigen/Core>
#include <array>
#include <string>

#include "core/camera/camera_model.h"
#include "core/common/status.h"
#include "core/geometry/se3.h"

namespace tunnelsam {

struct TagViewPose {
  Pose T_cam_tag;                 // best solution
  double viewing_angle_deg = 90;  // angle between the ray to the tag centre and its plane
  double ambiguity_ratio = 0;     // (err_best / err_second)^2: near 1 = could be flipped
  double rms_px = 0;              // corner reprojection RMS of the best solution
  double area_px = 0;             // of the corner quadrilateral
};

// TagSLAM's gates; each switchable (0 / false = off).
struct TagViewGates {
  double min_viewing_angle_deg = 0;  // tagslam_parameters.minimum_viewing_angle
  double min_area_px = 0;            // tagslam_parameters.minimum_tag_area
  bool ambiguity = true;             // drop when ratio > max_ambiguity_ratio below the angle
  double ambiguity_angle_deg = 60;
  double max_ambiguity_ratio = 0.3;
};

// Corners in TagCornerFactor's order and pixel convention. Fails (with the reason) when a
// corner cannot be unprojected or lies behind the camera's image plane, or IPPE fails.
Status EstimateTagViewPose(const CameraModel& camera, double tag_size,
                           const std::array<Eigen::Vector2d, 4>& corners, TagViewPose* out);

// Empty when the view passes, else which gate rejected it ("viewing_angle", "area",
// "ambiguity").
std::string FailedGate(const TagViewPose& view, const TagViewGates& gates);

}  // namespace tunnelsam

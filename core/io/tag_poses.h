// Tag poses in TagSLAM's poses.yaml form (a re-loadable `bodies:` section, read back by
// ReadTagslamConfig): used for the simulator's ground truth and for tag-SLAM results; and
// TagSLAM's tag_corners.txt (one line per corner: time tagid cameraid corner u v).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/geometry/se3.h"

namespace tunnelsam {

struct TagPose {
  int id = 0;
  double size = 0;
  Pose T_body_tag;
  // Sigmas (sqrt of the marginal diagonal, as TagSLAM writes them); zero: not written.
  Eigen::Vector3d position_sigma = Eigen::Vector3d::Zero();
  Eigen::Vector3d rotation_sigma = Eigen::Vector3d::Zero();
};

struct TagCornerRecord {
  int64_t t_ns = 0;
  int tag_id = 0, camera = 0, corner = 0;
  Eigen::Vector2d uv = Eigen::Vector2d::Zero();
};

// A body of a tag-SLAM solution: static bodies carry their pose (T_map_body) and sigmas.
struct BodyPoses {
  std::string name;
  bool is_static = true;
  std::optional<Pose> pose;
  Eigen::Vector3d position_sigma = Eigen::Vector3d::Zero();
  Eigen::Vector3d rotation_sigma = Eigen::Vector3d::Zero();
  std::vector<TagPose> tags;
};

// TagSLAM's poses.yaml: a `bodies:` list; rotations as rotation vectors.
Status WriteBodiesYaml(const std::string& path, const std::vector<BodyPoses>& bodies);
// One static body `body` (at the identity) holding `tags`.
Status WriteTagPosesYaml(const std::string& path, const std::string& body,
                         const std::vector<TagPose>& tags);
// Every tag with a pose in a poses.yaml-form file, in the map frame (T_map_body * T_body_tag).
Status ReadTagMapYaml(const std::string& path, std::map<int, Pose>* tags);
// Times as seconds with nine decimals (exact).
Status WriteTagCornersTxt(const std::string& path, const std::vector<TagCornerRecord>& corners);

}  // namespace tunnelsam

// Tag poses in TagSLAM's poses.yaml form (a re-loadable `bodies:` section): used for the
// simulator's ground truth and for tag-SLAM results.
#pragma once

#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/geometry/se3.h"

namespace tunnelsam {

struct TagPose {
  int id = 0;
  double size = 0;
  Pose T_body_tag;
};

// One static body `body` (at the identity) holding `tags`; rotations as rotation vectors.
Status WriteTagPosesYaml(const std::string& path, const std::string& body,
                         const std::vector<TagPose>& tags);

}  // namespace tunnelsam

// A coordinate of one tag point in the map (issue 7; TagSLAM's coordinate_measurements on a
// corner, and plane_measurements on tag centres): r = (n . (T_map_body T_body_tag c) - l) / sigma.
// Blocks: T_map_body, T_body_tag [p, q] (PoseManifold).
#pragma once

#include <ceres/autodiff_cost_function.h>

#include <Eigen/Core>

#include "factors/tag_distance_factor.h"

namespace tunnelsam {

class TagCoordinateFactor {
 public:
  TagCoordinateFactor(const Eigen::Vector3d& c, const Eigen::Vector3d& direction, double length,
                      double sigma)
      : c_(c), n_(direction.normalized()), l_(length), w_(1 / sigma) {}

  template <typename T>
  bool operator()(const T* body, const T* tag, T* r) const {
    r[0] = (n_.cast<T>().dot(TagPointInMap(body, tag, c_)) - T(l_)) * T(w_);
    return true;
  }

  static ceres::CostFunction* Create(const Eigen::Vector3d& c, const Eigen::Vector3d& direction,
                                     double length, double sigma) {
    return new ceres::AutoDiffCostFunction<TagCoordinateFactor, 1, 7, 7>(
        new TagCoordinateFactor(c, direction, length, sigma));
  }

 private:
  Eigen::Vector3d c_, n_;
  double l_, w_;
};

}  // namespace tunnelsam

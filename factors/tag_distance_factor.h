// Measured distance between two tag corners (issue 7; TagSLAM's distance_measurements):
// X_i = T_map_body_i T_body_tag_i c_i, r = (|X_1 - X_2| - d) / sigma.
// The two corners may share a body or even a tag, and Ceres does not accept one block
// twice in a residual, so the factor takes the distinct pose blocks [p, q] (PoseManifold) in
// order and, per corner, the indices of its body and tag block among them.
#pragma once

#include <ceres/dynamic_autodiff_cost_function.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>

namespace tunnelsam {

template <typename T>
Eigen::Matrix<T, 3, 1> TagPointInMap(const T* body, const T* tag, const Eigen::Vector3d& c) {
  using V3 = Eigen::Matrix<T, 3, 1>;
  using Q = Eigen::Quaternion<T>;
  const Eigen::Map<const V3> pb(body), pt(tag);
  const Eigen::Map<const Q> qb(body + 3), qt(tag + 3);
  return qb * (qt * c.cast<T>() + pt) + pb;
}

class TagDistanceFactor {
 public:
  // index = {body1, tag1, body2, tag2} into the distinct blocks (num_blocks of them).
  TagDistanceFactor(const Eigen::Vector3d& c1, const Eigen::Vector3d& c2, double distance,
                    double sigma, const std::array<int, 4>& index)
      : c1_(c1), c2_(c2), d_(distance), w_(1 / sigma), idx_(index) {}

  template <typename T>
  bool operator()(T const* const* x, T* r) const {
    const Eigen::Matrix<T, 3, 1> v =
        TagPointInMap(x[idx_[0]], x[idx_[1]], c1_) - TagPointInMap(x[idx_[2]], x[idx_[3]], c2_);
    r[0] = (v.norm() - T(d_)) * T(w_);
    return true;
  }

  static ceres::CostFunction* Create(const Eigen::Vector3d& c1, const Eigen::Vector3d& c2,
                                     double distance, double sigma, const std::array<int, 4>& index,
                                     int num_blocks) {
    auto* f = new ceres::DynamicAutoDiffCostFunction<TagDistanceFactor, 7>(
        new TagDistanceFactor(c1, c2, distance, sigma, index));
    for (int b = 0; b < num_blocks; ++b) f->AddParameterBlock(7);
    f->SetNumResiduals(1);
    return f;
  }

 private:
  Eigen::Vector3d c1_, c2_;
  double d_, w_;
  std::array<int, 4> idx_;
};

}  // namespace tunnelsam

// The estimator's parameter blocks, with addresses that never move while a ceres::Problem
// holds them (each block is its own heap object; std::map only links them): keyframe states
// [pose (7: p, q xyzw, PoseManifold), velocity (3), bias (6: ba, bg)] keyed by time, and
// knots [r, t, rho] (7, KnotManifold) keyed by their chain id, tag landmarks [p, q] (7,
// PoseManifold) keyed by tag id, and end walls [n, d] (4, WallManifold). Removing a block is the
// caller's business to do after removing it from every problem.
#pragma once

#include <cstdint>
#include <map>
#include <memory>

#include "core/common/status.h"
#include "core/geometry/se3.h"
#include "core/imu/preintegration.h"
#include "core/map/knot_chain.h"

namespace tunnelsam {

struct KeyframeState {
  int64_t t_ns = 0;
  double pose[7] = {0, 0, 0, 0, 0, 0, 1};
  double velocity[3] = {0, 0, 0};
  double bias[6] = {0, 0, 0, 0, 0, 0};

  Pose T_W_B() const;
  void SetPose(const Pose& T);
  Eigen::Vector3d v_W() const { return Eigen::Vector3d(velocity[0], velocity[1], velocity[2]); }
  void SetVelocity(const Eigen::Vector3d& v);
  ImuBias Bias() const;
  void SetBias(const ImuBias& b);
};

struct KnotState {
  int id = 0;
  double block[7] = {0, 0, 0, 1, 0, 0, 1};

  Knot ToKnot() const;
  void Set(const Knot& k);
};

// A static tag landmark: T_W_tag [p, q xyzw] (PoseManifold), TagSLAM's tag frame (z out of
// the face), black-square edge `size`.
struct TagState {
  int id = 0;
  double size = 0;
  double pose[7] = {0, 0, 0, 0, 0, 0, 1};

  Pose T_W_tag() const;
  void Set(const Pose& T);
};

// A flat end wall across the tube (gate, bulkhead): the plane n . x = d in W, block
// [n (unit), d] (WallManifold), keyed by its id.
struct WallState {
  int id = 0;
  double block[4] = {1, 0, 0, 0};

  Eigen::Vector3d n() const { return Eigen::Vector3d(block[0], block[1], block[2]).normalized(); }
  double d() const { return block[3]; }
  void Set(const Eigen::Vector3d& n, double d);
};

class StateStore {
 public:
  // Keyframe times must be unique; any order (windows insert at the end, batch anywhere).
  Status AddKeyframe(int64_t t_ns, KeyframeState** out);
  KeyframeState* keyframe(int64_t t_ns);  // nullptr if absent
  bool RemoveKeyframe(int64_t t_ns);
  const std::map<int64_t, std::unique_ptr<KeyframeState>>& keyframes() const { return kf_; }

  Status AddKnot(int id, const Knot& k, KnotState** out);
  KnotState* knot(int id);
  const KnotState* knot(int id) const;
  bool RemoveKnot(int id);
  const std::map<int, std::unique_ptr<KnotState>>& knots() const { return knots_; }

  Status AddTag(int id, double size, const Pose& T_W_tag, TagState** out);
  TagState* tag(int id);
  const TagState* tag(int id) const;
  const std::map<int, std::unique_ptr<TagState>>& tags() const { return tags_; }

  Status AddWall(int id, const Eigen::Vector3d& n, double d, WallState** out);
  WallState* wall(int id);
  const std::map<int, std::unique_ptr<WallState>>& walls() const { return walls_; }

 private:
  std::map<int64_t, std::unique_ptr<KeyframeState>> kf_;
  std::map<int, std::unique_ptr<KnotState>> knots_;
  std::map<int, std::unique_ptr<TagState>> tags_;
  std::map<int, std::unique_ptr<WallState>> walls_;
};

}  // namespace tunnelsam

#include "solvers/state_store.h"

namespace tunnelsam {

Pose KeyframeState::T_W_B() const {
  return Pose(Eigen::Quaterniond(pose[6], pose[3], pose[4], pose[5]).normalized(),
              Eigen::Vector3d(pose[0], pose[1], pose[2]));
}

void KeyframeState::SetPose(const Pose& T) {
  const Eigen::Quaterniond q = T.q.normalized();
  pose[0] = T.p.x(), pose[1] = T.p.y(), pose[2] = T.p.z();
  pose[3] = q.x(), pose[4] = q.y(), pose[5] = q.z(), pose[6] = q.w();
}

void KeyframeState::SetVelocity(const Eigen::Vector3d& v) {
  velocity[0] = v.x(), velocity[1] = v.y(), velocity[2] = v.z();
}

ImuBias KeyframeState::Bias() const {
  ImuBias b;
  b.acc = Eigen::Vector3d(bias[0], bias[1], bias[2]);
  b.gyro = Eigen::Vector3d(bias[3], bias[4], bias[5]);
  return b;
}

void KeyframeState::SetBias(const ImuBias& b) {
  for (int i = 0; i < 3; ++i) bias[i] = b.acc[i], bias[3 + i] = b.gyro[i];
}

Knot KnotState::ToKnot() const {
  Knot k;
  k.r = Eigen::Vector3d(block[0], block[1], block[2]);
  k.t = Eigen::Vector3d(block[3], block[4], block[5]).normalized();
  k.rho = block[6];
  return k;
}

void KnotState::Set(const Knot& k) {
  const Eigen::Vector3d t = k.t.normalized();
  for (int i = 0; i < 3; ++i) block[i] = k.r[i], block[3 + i] = t[i];
  block[6] = k.rho;
}

Status StateStore::AddKeyframe(int64_t t_ns, KeyframeState** out) {
  auto [it, inserted] = kf_.try_emplace(t_ns);
  if (!inserted)
    return Status::Error("state store: keyframe at " + std::to_string(t_ns) + " ns exists already");
  it->second = std::make_unique<KeyframeState>();
  it->second->t_ns = t_ns;
  if (out) *out = it->second.get();
  return Status::Ok();
}

KeyframeState* StateStore::keyframe(int64_t t_ns) {
  const auto it = kf_.find(t_ns);
  return it == kf_.end() ? nullptr : it->second.get();
}

bool StateStore::RemoveKeyframe(int64_t t_ns) { return kf_.erase(t_ns) > 0; }

Status StateStore::AddKnot(int id, const Knot& k, KnotState** out) {
  if (!(k.rho > 0) || !k.r.allFinite() || !(k.t.norm() > 0.5)) {
    return Status::Error("state store: knot " + std::to_string(id) +
                         " needs a finite position, a unit tangent and a positive radius");
  }
  auto [it, inserted] = knots_.try_emplace(id);
  if (!inserted) return Status::Error("state store: knot " + std::to_string(id) + " exists");
  it->second = std::make_unique<KnotState>();
  it->second->id = id;
  it->second->Set(k);
  if (out) *out = it->second.get();
  return Status::Ok();
}

KnotState* StateStore::knot(int id) {
  const auto it = knots_.find(id);
  return it == knots_.end() ? nullptr : it->second.get();
}

bool StateStore::RemoveKnot(int id) { return knots_.erase(id) > 0; }

}  // namespace tunnelsam

#include "solvers/state_store.h"

#include <cmath>

namespace tunnelsam {

Pose KeyframeState::T_W_B() const { return PoseFromBlock(pose); }
void KeyframeState::SetPose(const Pose& T) { PoseToBlock(T, pose); }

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

Pose TagState::T_W_tag() const { return PoseFromBlock(pose); }
void TagState::Set(const Pose& T) { PoseToBlock(T, pose); }

namespace {

// A new heap block under `key` (nullptr if the key exists) and a lookup, shared by both maps.
template <class K, class T>
T* Emplace(std::map<K, std::unique_ptr<T>>* m, K key) {
  auto [it, inserted] = m->try_emplace(key);
  if (!inserted) return nullptr;
  it->second = std::make_unique<T>();
  return it->second.get();
}

template <class K, class T>
T* Find(const std::map<K, std::unique_ptr<T>>& m, K key) {
  const auto it = m.find(key);
  return it == m.end() ? nullptr : it->second.get();
}

}  // namespace

Status StateStore::AddKeyframe(int64_t t_ns, KeyframeState** out) {
  KeyframeState* kf = Emplace(&kf_, t_ns);
  if (!kf) {
    return Status::Error("state store: keyframe at " + std::to_string(t_ns) + " ns exists already");
  }
  kf->t_ns = t_ns;
  if (out) *out = kf;
  return Status::Ok();
}

KeyframeState* StateStore::keyframe(int64_t t_ns) { return Find(kf_, t_ns); }

bool StateStore::RemoveKeyframe(int64_t t_ns) { return kf_.erase(t_ns) > 0; }

Status StateStore::AddKnot(int id, const Knot& k, KnotState** out) {
  if (!(k.rho > 0) || !k.r.allFinite() || !(k.t.norm() > 0.5)) {
    return Status::Error("state store: knot " + std::to_string(id) +
                         " needs a finite position, a unit tangent and a positive radius");
  }
  KnotState* ks = Emplace(&knots_, id);
  if (!ks) return Status::Error("state store: knot " + std::to_string(id) + " exists");
  ks->id = id;
  ks->Set(k);
  if (out) *out = ks;
  return Status::Ok();
}

KnotState* StateStore::knot(int id) { return Find(knots_, id); }
const KnotState* StateStore::knot(int id) const { return Find(knots_, id); }

bool StateStore::RemoveKnot(int id) { return knots_.erase(id) > 0; }

Status StateStore::AddTag(int id, double size, const Pose& T_W_tag, TagState** out) {
  if (!(size > 0) || !T_W_tag.p.allFinite() || !T_W_tag.q.coeffs().allFinite()) {
    return Status::Error("state store: tag " + std::to_string(id) + " has no finite pose or size");
  }
  TagState* t = Emplace(&tags_, id);
  if (!t) return Status::Error("state store: tag " + std::to_string(id) + " exists already");
  t->id = id;
  t->size = size;
  t->Set(T_W_tag);
  if (out) *out = t;
  return Status::Ok();
}

void WallState::Set(const Eigen::Vector3d& n, double d) {
  const Eigen::Vector3d u = n.normalized();
  for (int i = 0; i < 3; ++i) block[i] = u[i];
  block[3] = d;
}

Status StateStore::AddWall(int id, const Eigen::Vector3d& n, double d, WallState** out) {
  if (!n.allFinite() || !(n.norm() > 0) || !std::isfinite(d)) {
    return Status::Error("state store: wall " + std::to_string(id) + " has no finite plane");
  }
  WallState* w = Emplace(&walls_, id);
  if (!w) return Status::Error("state store: wall " + std::to_string(id) + " exists already");
  w->id = id;
  w->Set(n, d);
  if (out) *out = w;
  return Status::Ok();
}

WallState* StateStore::wall(int id) { return Find(walls_, id); }

TagState* StateStore::tag(int id) { return Find(tags_, id); }
const TagState* StateStore::tag(int id) const { return Find(tags_, id); }

}  // namespace tunnelsam

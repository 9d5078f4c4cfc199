#include "solvers/factor_builder.h"

#include <ceres/ceres.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <map>
#include <memory>

#include "core/geometry/manifolds.h"
#include "factors/bias_random_walk_factor.h"
#include "factors/cylinder_segment_factor.h"
#include "factors/gauge_prior_factor.h"
#include "factors/imu_factor.h"
#include "factors/keyframe_tag_factor.h"
#include "factors/knot_bend_change_factor.h"
#include "factors/knot_manifold.h"
#include "factors/pose_prior_factor.h"
#include "factors/rest_gravity_factor.h"
#include "factors/vector_prior_factor.h"
#include "factors/wall_plane_factor.h"

namespace tunnelsam {

void ProblemSink::Add(ceres::CostFunction* cost, ceres::LossFunction* loss,
                      const std::vector<double*>& blocks) {
  problem_->AddResidualBlock(cost, loss, blocks);
}

Status ChainFromStore(const StateStore& store, const MapConfig& map, KnotChain* chain,
                      int* id_offset) {
  *chain = KnotChain(map);
  const auto& knots = store.knots();
  if (knots.size() < 2) return Status::Error("fewer than two knots");
  const int first = knots.begin()->first, last = knots.rbegin()->first;
  if (last - first + 1 != static_cast<int>(knots.size())) {
    return Status::Error("knot ids are not consecutive");
  }
  // A chain numbers its first knot 0 and counts down with PushFront: keep the store's ids
  // when they contain 0 (the estimator's map grows from 0 in both directions).
  const int offset = first <= 0 && last >= 0 ? 0 : first;
  if (id_offset) *id_offset = offset;
  for (int id = offset; id <= last; ++id) {
    if (Status st = chain->PushBack(knots.at(id)->ToKnot()); !st.ok()) {
      return Status::Error("knot " + std::to_string(id) + ": " + st.message());
    }
  }
  for (int id = offset - 1; id >= first; --id) {
    if (Status st = chain->PushFront(knots.at(id)->ToKnot()); !st.ok()) {
      return Status::Error("knot " + std::to_string(id) + ": " + st.message());
    }
  }
  return Status::Ok();
}

FactorBuilder::FactorBuilder(const FactorsConfig& factors, const ImuNoise& imu_noise,
                             const Pose& T_B_L, const MapConfig& map)
    : factors_(factors),
      noise_(imu_noise),
      T_B_L_(T_B_L),
      map_(map),
      pose_manifold_(new PoseManifold),
      knot_manifold_(new KnotManifold),
      wall_manifold_(new WallManifold) {}

FactorBuilder::~FactorBuilder() = default;

void FactorBuilder::AddKeyframeBlocks(ceres::Problem* problem, KeyframeState* kf) const {
  problem->AddParameterBlock(kf->pose, 7, pose_manifold_.get());
  problem->AddParameterBlock(kf->velocity, 3);
  problem->AddParameterBlock(kf->bias, 6);
}

void FactorBuilder::AddKnotBlock(ceres::Problem* problem, KnotState* knot) const {
  problem->AddParameterBlock(knot->block, 7, knot_manifold_.get());
}

void FactorBuilder::AddTagBlock(ceres::Problem* problem, TagState* tag, bool constant) const {
  problem->AddParameterBlock(tag->pose, 7, pose_manifold_.get());
  if (constant) problem->SetParameterBlockConstant(tag->pose);
}

void FactorBuilder::AddWallBlock(ceres::Problem* problem, WallState* wall) const {
  problem->AddParameterBlock(wall->block, 4, wall_manifold_.get());
}

WallScanStatistic FactorBuilder::WallStatistic(const std::vector<ScanPoint>& points,
                                               const Eigen::Vector3d& n_L, double flatness) const {
  std::vector<Eigen::Vector3d> p_B;
  std::vector<double> sigma;
  for (const ScanPoint& p : points) {
    p_B.push_back(T_B_L_ * p.p_L);
    sigma.push_back(std::sqrt(n_L.dot(p.cov * n_L) + flatness * flatness));
  }
  return WallScanStatistic::FromPoints(p_B, sigma);
}

int FactorBuilder::AddWallScan(FactorSink* sink, KeyframeState* kf, WallState* wall,
                               const WallScanStatistic& scan) const {
  if (!factors_.wall.enabled || scan.points == 0) return 0;
  sink->Add(WallPlaneFactor::Create(scan), factors_.wall.MakeLoss(), {kf->pose, wall->block});
  return 1;
}

int FactorBuilder::AddImu(FactorSink* sink, KeyframeState* a, KeyframeState* b,
                          const ImuPreintegration& pim) const {
  int n = 0;
  if (factors_.imu.enabled) {
    sink->Add(ImuFactor::Create(pim), factors_.imu.MakeLoss(),
              {a->pose, a->velocity, a->bias, b->pose, b->velocity});
    ++n;
  }
  if (factors_.bias.enabled && pim.dt() > 0) {
    sink->Add(BiasRandomWalkFactor::Create(pim.dt(), noise_), factors_.bias.MakeLoss(),
              {a->bias, b->bias});
    ++n;
  }
  return n;
}

std::vector<ScanPoint> FactorBuilder::SelectScanPoints(const ProcessedScan& scan, int max_points,
                                                       const std::vector<PointLabel>* labels,
                                                       ScanAssociationStats* stats) const {
  std::vector<ScanPoint> out;
  const size_t n = scan.points.size();
  const bool use_labels = labels && labels->size() == n;
  size_t candidates = n;
  if (use_labels) {
    candidates = 0;
    for (PointLabel l : *labels) candidates += l == PointLabel::kWall;
    if (stats) stats->not_wall += static_cast<int>(n - candidates);
  }
  const size_t stride = max_points > 0 && candidates > static_cast<size_t>(max_points)
                            ? (candidates + max_points - 1) / max_points
                            : 1;
  size_t k = 0;
  for (size_t i = 0; i < n; ++i) {
    if (use_labels && (*labels)[i] != PointLabel::kWall) continue;
    if (k++ % stride != 0) continue;
    const ProcessedPoint& p = scan.points[i];
    if (!p.p.allFinite() || !p.cov.allFinite()) continue;
    out.push_back({p.p.cast<double>(), p.cov.cast<double>()});
  }
  return out;
}

std::vector<PointAssociation> FactorBuilder::Associate(const KeyframeState& kf,
                                                       const std::vector<ScanPoint>& points,
                                                       const KnotChain& chain,
                                                       ScanAssociationStats* st) const {
  std::vector<PointAssociation> out;
  if (!factors_.cylinder.enabled || points.empty()) return out;
  if (chain.size() < 2) {
    if (st) st->no_knots += static_cast<int>(points.size());
    return out;
  }
  const Pose T_W_L = kf.T_W_B() * T_B_L_;
  std::optional<double> hint;
  out.reserve(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector3d p_W = T_W_L * points[i].p_L;
    ClosestPointQuery q;
    q.u_hint = hint;
    const SpinePoint sp = chain.ClosestPoint(p_W, q);
    if (sp.beyond_end) {
      if (st) ++st->beyond_map;
      continue;
    }
    if (sp.ambiguous) {
      if (st) ++st->ambiguous;
      continue;
    }
    hint = sp.u;
    const int seg =
        std::clamp(static_cast<int>(std::floor(sp.u)), chain.front_id(), chain.back_id() - 1);
    // Sigma along the tunnel normal at the association, in the lidar frame.
    Eigen::Vector3d n_W = p_W - sp.position;
    n_W = n_W.norm() > 1e-9 ? Eigen::Vector3d(n_W.normalized()) : Eigen::Vector3d::UnitZ();
    const Eigen::Vector3d n_L = T_W_L.q.inverse() * n_W;
    const double sigma = std::sqrt(std::max(1e-8, n_L.dot(points[i].cov * n_L)));
    out.push_back({static_cast<int>(i), seg, sigma});
    if (st) ++st->added;
  }
  return out;
}

int FactorBuilder::AddCylinder(FactorSink* sink, KeyframeState* kf,
                               const std::vector<ScanPoint>& points,
                               const std::vector<PointAssociation>& assoc,
                               StateStore* store) const {
  if (!factors_.cylinder.enabled) return 0;
  // One residual block per segment (CylinderSegmentFactor), its points in association order.
  std::map<int, std::unique_ptr<CylinderSegmentFactor>> blocks;
  int n = 0;
  for (const PointAssociation& a : assoc) {
    if (!store->knot(a.segment) || !store->knot(a.segment + 1) || a.point < 0 ||
        a.point >= static_cast<int>(points.size())) {
      continue;
    }
    auto& f = blocks[a.segment];
    if (!f) f = std::make_unique<CylinderSegmentFactor>(T_B_L_, factors_.cylinder.MakeLoss());
    f->AddPoint(points[a.point].p_L, a.sigma);
    ++n;
  }
  if (factors_.cylinder_degenerate_sigma > 0 && !blocks.empty()) {
    // The scan's information on the pose's position with the knots held, at the current
    // estimate (the robust weights included); directions below 1 / sigma^2 are degenerate.
    Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
    std::vector<double> r, J;
    for (auto& [segment, f] : blocks) {
      const double* x[3] = {kf->pose, store->knot(segment)->block, store->knot(segment + 1)->block};
      const int m = f->num_residuals();
      r.resize(static_cast<size_t>(m));
      J.resize(static_cast<size_t>(7 * m));
      double* jac[3] = {J.data(), nullptr, nullptr};
      if (!f->Evaluate(x, r.data(), jac)) continue;
      const Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, 7, Eigen::RowMajor>> M(J.data(),
                                                                                          m, 7);
      H.noalias() += M.leftCols<3>().transpose() * M.leftCols<3>();
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(H);
    const double floor =
        1.0 / (factors_.cylinder_degenerate_sigma * factors_.cylinder_degenerate_sigma);
    Eigen::Matrix3d P = Eigen::Matrix3d::Identity();
    for (int i = 0; i < 3; ++i) {
      if (es.eigenvalues()(i) < floor)
        P -= es.eigenvectors().col(i) * es.eigenvectors().col(i).transpose();
    }
    if (es.eigenvalues()(0) < floor) {
      for (auto& [segment, f] : blocks) {
        f->SetPositionProjector(P, kf->pose, store->knot(segment)->block,
                                store->knot(segment + 1)->block);
      }
    }
  }
  for (auto& [segment, f] : blocks) {
    sink->Add(f.release(), nullptr,
              {kf->pose, store->knot(segment)->block, store->knot(segment + 1)->block});
  }
  return n;
}

ScanAssociationStats FactorBuilder::AddScan(FactorSink* sink, KeyframeState* kf,
                                            const ProcessedScan& scan, StateStore* store,
                                            int max_points,
                                            const std::vector<PointLabel>* labels) const {
  ScanAssociationStats st;
  if (!factors_.cylinder.enabled || scan.points.empty()) return st;
  const std::vector<ScanPoint> points = SelectScanPoints(scan, max_points, labels, &st);
  KnotChain chain(map_);
  int offset = 0;
  if (!ChainFromStore(*store, map_, &chain, &offset).ok()) {
    st.no_knots = static_cast<int>(points.size());
    return st;
  }
  std::vector<PointAssociation> assoc = Associate(*kf, points, chain, &st);
  for (PointAssociation& a : assoc) a.segment += offset;
  AddCylinder(sink, kf, points, assoc, store);
  return st;
}

int FactorBuilder::AddGaugePrior(FactorSink* sink, KeyframeState* kf, const Pose& T0,
                                 double sigma_position, double sigma_yaw) const {
  if (!factors_.prior.enabled) return 0;
  sink->Add(GaugePriorFactor::Create(T0, sigma_position, sigma_yaw), factors_.prior.MakeLoss(),
            {kf->pose});
  return 1;
}

int FactorBuilder::AddBiasWalk(FactorSink* sink, KeyframeState* a, KeyframeState* b,
                               double dt) const {
  if (!factors_.bias.enabled || !(dt > 0)) return 0;
  sink->Add(BiasRandomWalkFactor::Create(dt, noise_), factors_.bias.MakeLoss(), {a->bias, b->bias});
  return 1;
}

int FactorBuilder::AddPosePrior(FactorSink* sink, KeyframeState* kf, const Pose& T0,
                                const Matrix6d& S) const {
  if (!factors_.prior.enabled) return 0;
  sink->Add(PosePriorFactor::Create(T0, S), factors_.prior.MakeLoss(), {kf->pose});
  return 1;
}

int FactorBuilder::AddVelocityPrior(FactorSink* sink, KeyframeState* kf, const Eigen::Vector3d& v0,
                                    double sigma) const {
  if (!factors_.prior.enabled) return 0;
  sink->Add(new VectorPriorFactor<3>(v0, Eigen::Vector3d::Constant(sigma)),
            factors_.prior.MakeLoss(), {kf->velocity});
  return 1;
}

int FactorBuilder::AddStatePrior(FactorSink* sink, KeyframeState* kf, const Eigen::Vector3d& v0,
                                 const ImuBias& b0, double sigma_velocity, double sigma_acc_bias,
                                 double sigma_gyro_bias) const {
  if (!factors_.prior.enabled) return 0;
  AddVelocityPrior(sink, kf, v0, sigma_velocity);
  Eigen::Matrix<double, 6, 1> b, sb;
  b << b0.acc, b0.gyro;
  sb << Eigen::Vector3d::Constant(sigma_acc_bias), Eigen::Vector3d::Constant(sigma_gyro_bias);
  sink->Add(new VectorPriorFactor<6>(b, sb), factors_.prior.MakeLoss(), {kf->bias});
  return 2;
}

int FactorBuilder::AddRestGravity(FactorSink* sink, KeyframeState* kf,
                                  const Eigen::Vector3d& f_mean, const Eigen::Matrix3d& dR_rest_kf,
                                  double sigma) const {
  if (!factors_.rest_gravity.enabled || !(sigma > 0)) return 0;
  sink->Add(RestGravityFactor::Create(f_mean, dR_rest_kf, sigma), factors_.rest_gravity.MakeLoss(),
            {kf->pose, kf->bias});
  return 1;
}

int FactorBuilder::AddZeroVelocity(FactorSink* sink, KeyframeState* kf, double sigma) const {
  if (!factors_.zero_velocity.enabled) return 0;
  sink->Add(new VectorPriorFactor<3>(Eigen::Vector3d::Zero(), Eigen::Vector3d::Constant(sigma)),
            factors_.zero_velocity.MakeLoss(), {kf->velocity});
  return 1;
}

int FactorBuilder::AddTagCorners(FactorSink* sink, KeyframeState* kf, TagState* tag,
                                 const CameraModel* camera, const Pose& T_B_C,
                                 const std::array<Eigen::Vector2d, 4>& corners, double pixel_noise,
                                 double max_error_px) const {
  if (!factors_.tags.enabled) return 0;
  auto f = std::make_unique<KeyframeTagFactor>(camera, tag->size, corners, pixel_noise, T_B_C);
  // Gate at the current values: a factor Ceres cannot evaluate there (a corner outside the
  // camera's field of view) would fail the whole solve or marginalisation.
  double r[8];
  const double* x[2] = {kf->pose, tag->pose};
  if (!f->Evaluate(x, r, nullptr)) return 0;
  const double rms_px = Eigen::Map<const Eigen::Matrix<double, 8, 1>>(r).norm() * pixel_noise / 2;
  if (max_error_px > 0 && !(rms_px <= max_error_px)) return 0;
  sink->Add(f.release(), factors_.tags.MakeLoss(), {kf->pose, tag->pose});
  return 1;
}

int FactorBuilder::AddKnotPair(FactorSink* sink, KnotState* a, KnotState* b,
                               const KnotChainSigmas& sigmas) const {
  if (!factors_.knot_chain.enabled) return 0;
  sink->Add(KnotChainFactor::Create(map_.chord, sigmas), factors_.knot_chain.MakeLoss(),
            {a->block, b->block});
  return 1;
}

int FactorBuilder::AddKnotTriple(FactorSink* sink, KnotState* a, KnotState* b, KnotState* c,
                                 const KnotChainSigmas& sigmas) const {
  if (!factors_.knot_chain.enabled || !(sigmas.curvature_change > 0)) return 0;
  sink->Add(KnotBendChangeFactor::Create(map_.chord, sigmas.curvature_change),
            factors_.knot_chain.MakeLoss(), {a->block, b->block, c->block});
  return 1;
}

int FactorBuilder::AddKnotChain(FactorSink* sink, StateStore* store,
                                const KnotChainSigmas& sigmas) const {
  int n = 0;
  KnotState *prev = nullptr, *prev2 = nullptr;
  for (const auto& [id, ks] : store->knots()) {
    if (prev && prev->id + 1 == id) {
      n += AddKnotPair(sink, prev, ks.get(), sigmas);
      if (prev2 && prev2->id + 2 == id) n += AddKnotTriple(sink, prev2, prev, ks.get(), sigmas);
    }
    prev2 = prev;
    prev = ks.get();
  }
  return n;
}

}  // namespace tunnelsam

#include "solvers/factor_builder.h"

#include <ceres/ceres.h>

#include <cmath>

#include "core/geometry/manifolds.h"
#include "factors/bias_random_walk_factor.h"
#include "factors/cylinder_point_factor.h"
#include "factors/gauge_prior_factor.h"
#include "factors/imu_factor.h"
#include "factors/knot_manifold.h"

namespace tunnelsam {

FactorBuilder::FactorBuilder(const FactorsConfig& factors, const ImuNoise& imu_noise,
                             const Pose& T_B_L, const MapConfig& map)
    : factors_(factors),
      noise_(imu_noise),
      T_B_L_(T_B_L),
      map_(map),
      pose_manifold_(new PoseManifold),
      knot_manifold_(new KnotManifold) {}

FactorBuilder::~FactorBuilder() = default;

void FactorBuilder::AddKeyframeBlocks(ceres::Problem* problem, KeyframeState* kf) const {
  problem->AddParameterBlock(kf->pose, 7, pose_manifold_.get());
  problem->AddParameterBlock(kf->velocity, 3);
  problem->AddParameterBlock(kf->bias, 6);
}

void FactorBuilder::AddKnotBlock(ceres::Problem* problem, KnotState* knot) const {
  problem->AddParameterBlock(knot->block, 7, knot_manifold_.get());
}

int FactorBuilder::AddImu(ceres::Problem* problem, KeyframeState* a, KeyframeState* b,
                          const ImuPreintegration& pim) const {
  int n = 0;
  if (factors_.imu.enabled) {
    problem->AddResidualBlock(ImuFactor::Create(pim), factors_.imu.MakeLoss(), a->pose, a->velocity,
                              a->bias, b->pose, b->velocity);
    ++n;
  }
  if (factors_.bias.enabled && pim.dt() > 0) {
    problem->AddResidualBlock(BiasRandomWalkFactor::Create(pim.dt(), noise_),
                              factors_.bias.MakeLoss(), a->bias, b->bias);
    ++n;
  }
  return n;
}

ScanAssociationStats FactorBuilder::AddScan(ceres::Problem* problem, KeyframeState* kf,
                                            const ProcessedScan& scan, StateStore* store,
                                            int max_points,
                                            const std::vector<PointLabel>* labels) const {
  ScanAssociationStats st;
  if (!factors_.cylinder.enabled || scan.points.empty()) return st;
  // The chain at the current estimate; chain index i is store id first + i.
  KnotChain chain(map_);
  const auto& knots = store->knots();
  if (knots.size() < 2) {
    st.no_knots = static_cast<int>(scan.points.size());
    return st;
  }
  const int first = knots.begin()->first;
  int expect = first;
  for (const auto& [id, ks] : knots) {
    if (id != expect++ || !chain.PushBack(ks->ToKnot()).ok()) {
      st.no_knots = static_cast<int>(scan.points.size());
      return st;  // ids not consecutive or knots inconsistent: no association possible
    }
  }
  const Pose T_W_L = kf->T_W_B() * T_B_L_;
  const size_t n = scan.points.size();
  const size_t stride =
      max_points > 0 && n > static_cast<size_t>(max_points) ? (n + max_points - 1) / max_points : 1;
  std::optional<double> hint;
  const bool use_labels = labels && labels->size() == n;
  for (size_t i = 0; i < n; i += stride) {
    if (use_labels && (*labels)[i] != PointLabel::kWall) {
      ++st.not_wall;
      continue;
    }
    const ProcessedPoint& p = scan.points[i];
    const Eigen::Vector3d p_L = p.p.cast<double>();
    const Eigen::Vector3d p_W = T_W_L * p_L;
    ClosestPointQuery q;
    q.u_hint = hint;
    const SpinePoint sp = chain.ClosestPoint(p_W, q);
    if (sp.beyond_end) {
      ++st.beyond_map;
      continue;
    }
    if (sp.ambiguous) {
      ++st.ambiguous;
      continue;
    }
    hint = sp.u;
    const int seg =
        std::clamp(static_cast<int>(std::floor(sp.u)), chain.front_id(), chain.back_id() - 1);
    // Sigma along the tunnel normal at the association, in the lidar frame.
    Eigen::Vector3d n_W = p_W - sp.position;
    n_W = n_W.norm() > 1e-9 ? Eigen::Vector3d(n_W.normalized()) : Eigen::Vector3d::UnitZ();
    const Eigen::Vector3d n_L = T_W_L.q.inverse() * n_W;
    const double sigma = std::sqrt(std::max(1e-8, n_L.dot(p.cov.cast<double>() * n_L)));
    problem->AddResidualBlock(CylinderPointFactor::Create(p_L, T_B_L_, sigma),
                              factors_.cylinder.MakeLoss(), kf->pose,
                              store->knot(first + seg)->block, store->knot(first + seg + 1)->block);
    ++st.added;
  }
  return st;
}

int FactorBuilder::AddGaugePrior(ceres::Problem* problem, KeyframeState* kf, double sigma_position,
                                 double sigma_yaw) const {
  if (!factors_.prior.enabled) return 0;
  problem->AddResidualBlock(GaugePriorFactor::Create(kf->T_W_B(), sigma_position, sigma_yaw),
                            factors_.prior.MakeLoss(), kf->pose);
  return 1;
}

int FactorBuilder::AddKnotChain(ceres::Problem* problem, StateStore* store,
                                const KnotChainSigmas& sigmas) const {
  if (!factors_.knot_chain.enabled) return 0;
  int n = 0;
  KnotState* prev = nullptr;
  for (const auto& [id, ks] : store->knots()) {
    if (prev && prev->id + 1 == id) {
      problem->AddResidualBlock(KnotChainFactor::Create(map_.chord, sigmas),
                                factors_.knot_chain.MakeLoss(), prev->block, ks->block);
      ++n;
    }
    prev = ks.get();
  }
  return n;
}

}  // namespace tunnelsam

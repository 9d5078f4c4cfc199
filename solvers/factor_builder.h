// One factor builder for the window and the batch: adds a keyframe's blocks with their
// manifolds, the IMU (ImuFactor + BiasRandomWalkFactor) between keyframes, a keyframe
// scan's cylinder residuals against the knots of a StateStore, and the knot-chain
// smoothness, each family only when enabled in FactorsConfig and with its configured loss.
// Ceres headers stay in the .cc; the builder owns the manifolds, so it must outlive the
// problems it fills (create them with Problem::Options::manifold_ownership =
// DO_NOT_TAKE_OWNERSHIP, see MakeProblemOptions()).
#pragma once

#include <memory>

#include "core/geometry/se3.h"
#include "core/imu/preintegration.h"
#include "factors/knot_chain_factor.h"
#include "frontends/lidar/knot_fitter.h"
#include "frontends/lidar/scan_preprocessor.h"
#include "solvers/factor_config.h"
#include "solvers/state_store.h"

namespace ceres {
class Manifold;
class Problem;
}  // namespace ceres

namespace tunnelsam {

struct ScanAssociationStats {
  int added = 0, beyond_map = 0, ambiguous = 0, no_knots = 0, not_wall = 0;
};

class FactorBuilder {
 public:
  FactorBuilder(const FactorsConfig& factors, const ImuNoise& imu_noise, const Pose& T_B_L,
                const MapConfig& map = MapConfig());
  ~FactorBuilder();

  // Pose (PoseManifold), velocity and bias blocks of a keyframe.
  void AddKeyframeBlocks(ceres::Problem* problem, KeyframeState* kf) const;
  // A knot block (KnotManifold).
  void AddKnotBlock(ceres::Problem* problem, KnotState* knot) const;
  // factors.imu: ImuFactor a -> b; factors.bias: the bias random walk over pim.dt().
  int AddImu(ceres::Problem* problem, KeyframeState* a, KeyframeState* b,
             const ImuPreintegration& pim) const;
  // factors.cylinder: each (subsampled, at most max_points) point of the keyframe's scan is
  // associated at the current estimate with the chain segment it projects onto and becomes
  // a CylinderPointFactor on (pose, knot a, knot b), its sigma the point covariance along
  // the tunnel normal there. Points beyond the chain's ends or with ambiguous closest points
  // are skipped (counted), and with `labels` (FitTunnelKnots' labels of the same scan) every
  // point that is not wall (obstacles, the tube's ends: not on the modelled surface).
  // Associations hold for one solve; re-associate by rebuilding after the estimate moved.
  // The store's knots must have consecutive ids.
  ScanAssociationStats AddScan(ceres::Problem* problem, KeyframeState* kf,
                               const ProcessedScan& scan, StateStore* store, int max_points,
                               const std::vector<PointLabel>* labels = nullptr) const;
  // factors.prior: the gauge, position and world yaw of one keyframe held at its current
  // value (GaugePriorFactor; roll and pitch stay with gravity).
  int AddGaugePrior(ceres::Problem* problem, KeyframeState* kf, double sigma_position = 1e-3,
                    double sigma_yaw = 1e-4) const;
  // factors.knot_chain: KnotChainFactor between consecutive knots of the store.
  int AddKnotChain(ceres::Problem* problem, StateStore* store, const KnotChainSigmas& sigmas) const;

 private:
  FactorsConfig factors_;
  ImuNoise noise_;
  Pose T_B_L_;
  MapConfig map_;
  std::unique_ptr<ceres::Manifold> pose_manifold_, knot_manifold_;
};

}  // namespace tunnelsam

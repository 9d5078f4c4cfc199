// One factor builder for the window and the batch: adds a keyframe's blocks with their
// manifolds, the IMU (ImuFactor + BiasRandomWalkFactor) between keyframes, a keyframe
// scan's cylinder residuals against the knots of a StateStore, the knot-chain smoothness,
// tag corners against tag landmarks and the gauge, each family only when enabled in
// FactorsConfig and with its configured loss. Factors go to a FactorSink: a ceres::Problem
// (ProblemSink) or the marginaliser, so both see exactly the same residuals. Ceres headers stay in
// the .cc; the builder owns the manifolds, so it must outlive the problems it fills (create them
// with Problem::Options::manifold_ownership = DO_NOT_TAKE_OWNERSHIP).
#pragma once

#include <array>
#include <memory>
#include <vector>

#include "core/camera/camera_model.h"
#include "core/geometry/se3.h"
#include "core/imu/preintegration.h"
#include "factors/knot_chain_factor.h"
#include "frontends/lidar/knot_fitter.h"
#include "frontends/lidar/scan_preprocessor.h"
#include "solvers/factor_config.h"
#include "solvers/state_store.h"

namespace ceres {
class CostFunction;
class LossFunction;
class Manifold;
class Problem;
}  // namespace ceres

namespace tunnelsam {

struct WallScanStatistic;  // factors/wall_plane_factor.h

// Receives residual blocks; takes ownership of cost and loss (loss may be null).
class FactorSink {
 public:
  virtual ~FactorSink() = default;
  virtual void Add(ceres::CostFunction* cost, ceres::LossFunction* loss,
                   const std::vector<double*>& blocks) = 0;
};

class ProblemSink final : public FactorSink {
 public:
  explicit ProblemSink(ceres::Problem* problem) : problem_(problem) {}
  void Add(ceres::CostFunction* cost, ceres::LossFunction* loss,
           const std::vector<double*>& blocks) override;

 private:
  ceres::Problem* problem_;
};

// A scan point kept for cylinder residuals (lidar frame) with its covariance.
struct ScanPoint {
  Eigen::Vector3d p_L = Eigen::Vector3d::Zero();
  Eigen::Matrix3d cov = Eigen::Matrix3d::Identity();
};
// A point associated with the chain segment [segment, segment + 1] (store knot ids).
struct PointAssociation {
  int point = 0, segment = 0;
  double sigma = 0;  // point sigma along the tunnel normal there [m]
};

struct ScanAssociationStats {
  int added = 0, beyond_map = 0, ambiguous = 0, no_knots = 0, not_wall = 0;
};

// The chain of a store's knots at their current values; store id = chain id + *id_offset
// (0 whenever the store's ids contain 0). An error (naming the knot) when the ids are not
// consecutive or neighbouring knots are inconsistent.
Status ChainFromStore(const StateStore& store, const MapConfig& map, KnotChain* chain,
                      int* id_offset = nullptr);

class FactorBuilder {
 public:
  FactorBuilder(const FactorsConfig& factors, const ImuNoise& imu_noise, const Pose& T_B_L,
                const MapConfig& map = MapConfig());
  ~FactorBuilder();

  const FactorsConfig& factors() const { return factors_; }
  const ceres::Manifold* pose_manifold() const { return pose_manifold_.get(); }
  const ceres::Manifold* knot_manifold() const { return knot_manifold_.get(); }
  const ceres::Manifold* wall_manifold() const { return wall_manifold_.get(); }

  // Pose (PoseManifold), velocity and bias blocks of a keyframe.
  void AddKeyframeBlocks(ceres::Problem* problem, KeyframeState* kf) const;
  // A knot block (KnotManifold).
  void AddKnotBlock(ceres::Problem* problem, KnotState* knot) const;
  // A tag landmark block (PoseManifold), held constant when `constant`.
  void AddTagBlock(ceres::Problem* problem, TagState* tag, bool constant) const;
  // An end-wall block (WallManifold).
  void AddWallBlock(ceres::Problem* problem, WallState* wall) const;

  // factors.imu: ImuFactor a -> b; factors.bias: the bias random walk over pim.dt().
  int AddImu(FactorSink* sink, KeyframeState* a, KeyframeState* b,
             const ImuPreintegration& pim) const;

  // The points of a scan used for cylinder residuals: every stride-th of at most
  // max_points, and with `labels` (FitTunnelKnots' labels of the same scan) only wall
  // points (obstacles and the tube's ends are not on the modelled surface).
  std::vector<ScanPoint> SelectScanPoints(const ProcessedScan& scan, int max_points,
                                          const std::vector<PointLabel>* labels,
                                          ScanAssociationStats* stats = nullptr) const;
  // Associates each point at the keyframe's current pose with the chain segment it
  // projects onto; points beyond the chain's ends or with ambiguous closest points are
  // skipped (counted). Associations hold for one solve; re-associate after the estimate
  // moved. Nothing when factors.cylinder is off.
  std::vector<PointAssociation> Associate(const KeyframeState& kf,
                                          const std::vector<ScanPoint>& points,
                                          const KnotChain& chain,
                                          ScanAssociationStats* stats) const;
  // factors.cylinder: the associations' CylinderPointFactor residuals, one
  // CylinderSegmentFactor block (robust loss inside) per segment on (pose, knot a, knot b).
  // Directions along which these blocks together locate the pose worse than
  // factors.cylinder_degenerate_sigma (at the current values, knots held) are removed from
  // every block's view of the pose's and the knots' positions (SetPositionProjector, anchored
  // at the current values). Returns the number of points.
  int AddCylinder(FactorSink* sink, KeyframeState* kf, const std::vector<ScanPoint>& points,
                  const std::vector<PointAssociation>& assoc, StateStore* store) const;
  // SelectScanPoints + Associate (against the store's chain) + AddCylinder.
  ScanAssociationStats AddScan(FactorSink* sink, KeyframeState* kf, const ProcessedScan& scan,
                               StateStore* store, int max_points,
                               const std::vector<PointLabel>* labels = nullptr) const;

  // factors.prior: the gauge, position and world yaw of one keyframe held at T0
  // (GaugePriorFactor; roll and pitch stay with gravity).
  int AddGaugePrior(FactorSink* sink, KeyframeState* kf, const Pose& T0,
                    double sigma_position = 1e-3, double sigma_yaw = 1e-4) const;
  // factors.bias: the bias random walk alone between keyframes dt apart (across an IMU
  // dropout, where no IMU factor links them).
  int AddBiasWalk(FactorSink* sink, KeyframeState* a, KeyframeState* b, double dt) const;
  // factors.prior: the whole pose of one keyframe held at T0 with the square-root information
  // S on [rotation, translation] in T0's body frame (PosePriorFactor; a restart's
  // re-localisation).
  int AddPosePrior(FactorSink* sink, KeyframeState* kf, const Pose& T0, const Matrix6d& S) const;
  // factors.prior: the velocity of one keyframe held at v0 with this sigma per component.
  int AddVelocityPrior(FactorSink* sink, KeyframeState* kf, const Eigen::Vector3d& v0,
                       double sigma) const;
  // factors.prior: velocity and bias of one keyframe held at v0, b0 with these sigmas (the
  // start of a flight; per component).
  int AddStatePrior(FactorSink* sink, KeyframeState* kf, const Eigen::Vector3d& v0,
                    const ImuBias& b0, double sigma_velocity, double sigma_acc_bias,
                    double sigma_gyro_bias) const;
  // factors.zero_velocity: v_W = 0 with this sigma per component (a keyframe inside an
  // interval where the IMU was still: ZUPT).
  int AddZeroVelocity(FactorSink* sink, KeyframeState* kf, double sigma) const;
  // factors.rest_gravity: the mean specific force f_mean of a still interval ending dR before
  // the keyframe (RestGravityFactor), sigma per axis.
  int AddRestGravity(FactorSink* sink, KeyframeState* kf, const Eigen::Vector3d& f_mean,
                     const Eigen::Matrix3d& dR_rest_kf, double sigma) const;
  // factors.knot_chain: KnotChainFactor between knots a and a + 1.
  int AddKnotPair(FactorSink* sink, KnotState* a, KnotState* b,
                  const KnotChainSigmas& sigmas) const;
  // factors.tags: a KeyframeTagFactor on (keyframe pose, tag pose): the detection's corners
  // (camera model convention) in `camera`, fixed at T_B_C in the keyframe body. Not added
  // (returns 0) when it cannot be evaluated at the current values or its corner RMS there
  // exceeds max_error_px (> 0).
  int AddTagCorners(FactorSink* sink, KeyframeState* kf, TagState* tag, const CameraModel* camera,
                    const Pose& T_B_C, const std::array<Eigen::Vector2d, 4>& corners,
                    double pixel_noise, double max_error_px) const;
  // One end wall's points in one scan (lidar frame), compressed for WallPlaneFactor: each
  // point's sigma along the measured normal n_L from its covariance and `flatness` in
  // quadrature.
  WallScanStatistic WallStatistic(const std::vector<ScanPoint>& points, const Eigen::Vector3d& n_L,
                                  double flatness) const;
  // factors.wall: a WallPlaneFactor on (keyframe pose, wall); 0 for an empty statistic.
  int AddWallScan(FactorSink* sink, KeyframeState* kf, WallState* wall,
                  const WallScanStatistic& scan) const;
  // factors.knot_chain: KnotBendChangeFactor on knots a, a + 1, a + 2 (if
  // sigmas.curvature_change > 0).
  int AddKnotTriple(FactorSink* sink, KnotState* a, KnotState* b, KnotState* c,
                    const KnotChainSigmas& sigmas) const;
  // AddKnotPair (and AddKnotTriple) over all consecutive knots of the store.
  int AddKnotChain(FactorSink* sink, StateStore* store, const KnotChainSigmas& sigmas) const;

 private:
  FactorsConfig factors_;
  ImuNoise noise_;
  Pose T_B_L_;
  MapConfig map_;
  std::unique_ptr<ceres::Manifold> pose_manifold_, knot_manifold_, wall_manifold_;
};

}  // namespace tunnelsam

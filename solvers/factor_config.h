// Per-family switches of the factor graph (issue 6: ablations depend on them): every factor
// family can be disabled, reweighted and given a robust loss in config, as
// `factors.<family>.{enabled, weight, loss, loss_scale}`. The factor builder asks a family's
// config for the Ceres loss of each residual block it adds.
#pragma once

#include <string>

namespace ceres {
class LossFunction;  // ceres/loss_function.h stays out of the config headers
}  // namespace ceres

namespace tunnelsam {

struct FactorFamilyConfig {
  bool enabled = true;
  double weight = 1.0;        // multiplies the whitened residual's square (information)
  std::string loss = "none";  // none | huber | cauchy | soft_l1 | arctan | tukey
  double loss_scale = 1.0;    // where the loss bends, in whitened units (sigmas)

  FactorFamilyConfig() = default;
  FactorFamilyConfig(bool on, std::string l, double scale)
      : enabled(on), loss(std::move(l)), loss_scale(scale) {}

  bool IsValid(const std::string& family, std::string* why) const;
  // A new loss for one residual block (Ceres takes ownership), nullptr for plain least
  // squares with weight 1; weight != 1 wraps the loss in ceres::ScaledLoss.
  ceres::LossFunction* MakeLoss() const;

  template <class V>
  void Visit(V& v) {
    v("enabled", enabled, "add this factor family to the graph");
    v("weight", weight, "scales the family's information (1 = as modelled)");
    v("loss", loss, "robust loss: none, huber, cauchy, soft_l1, arctan, tukey");
    v("loss_scale", loss_scale, "robust loss scale in sigmas");
  }
};

// The families of DESIGN's graph. Flow arrives with its issue; it is listed so configs and
// ablation scripts can name it already (enabling it is an error until then).
struct FactorsConfig {
  FactorFamilyConfig imu;                                   // ImuFactor
  FactorFamilyConfig bias;                                  // BiasRandomWalkFactor
  FactorFamilyConfig cylinder{true, "cauchy", 2.5};         // CylinderPointFactor
  FactorFamilyConfig normal_tangent{false, "cauchy", 2.5};  // NormalTangentFactor
  FactorFamilyConfig knot_chain;                            // KnotChainFactor
  FactorFamilyConfig watson{false, "none", 1.0};            // WatsonTangentPrior
  FactorFamilyConfig prior;                                 // marginalisation / initial priors
  FactorFamilyConfig zero_velocity{true, "huber", 3.0};     // v = 0 where the IMU is still
  // RestGravityFactor: the still start's mean specific force (tilt + accelerometer bias). Off:
  // a correct measurement that made the window worse wherever the IMU is noisy (24 seeds of the
  // 60 s flight: world axial RMSE 32.0 -> 39.0 cm, NEES 16 -> 25), though it is what holds the
  // start once window.zupt_max_accel refuses the updates during the climb's first half second
  // (docs/ESTIMATOR.md, "Measured 2026-12-24 (night)").
  FactorFamilyConfig rest_gravity{false, "none", 1.0};
  FactorFamilyConfig flow{false, "huber", 1.0};  // flow speed (issue 6+)
  FactorFamilyConfig tags{true, "huber", 1.5};   // AprilTag corners (KeyframeTagFactor)
  // End walls: one WallPlaneFactor per scan and wall (3 residuals: its inliers' offset and two
  // tilts), so the loss acts on a chi-square with 3 degrees of freedom (3: 3 % of good scans
  // are down-weighted at all).
  FactorFamilyConfig wall{true, "huber", 3.0};
  // Degenerate directions of a scan (Zhang, Kaess and Singh, "On degeneracy of
  // optimization-based state estimation problems", ICRA 2016, as LOAM / LIO-SAM use it): a
  // keyframe whose cylinder residuals alone (knots held) locate its position along some
  // direction to worse than this sigma [m] give no information along it: the blocks see the
  // positions of the pose and the knots with their motion along it since the blocks were
  // built removed (CylinderSegmentFactor::SetPositionProjector), so the IMU carries it. In a
  // straight tube that is the axis: the estimated map's own noise (a millimetre of radius change
  // between knots, a milliradian of tangent kink) gives every scan a false axial sigma of 0.3-0.8
  // m, and summed over hundreds of scans against the knot chain the window claimed 15 cm where it
  // was metres off (issue 6). Bends and the incline transition give 0.01-0.12 m per scan and keep
  // theirs. 0: off.
  double cylinder_degenerate_sigma = 0.2;

  bool IsValid(std::string* why) const;
  template <class V>
  void Visit(V& v) {
    v.Section("imu", imu);
    v.Section("bias", bias);
    v.Section("cylinder", cylinder);
    v.Section("normal_tangent", normal_tangent);
    v.Section("knot_chain", knot_chain);
    v.Section("watson", watson);
    v.Section("prior", prior);
    v.Section("zero_velocity", zero_velocity);
    v.Section("rest_gravity", rest_gravity);
    v.Section("flow", flow);
    v.Section("tags", tags);
    v.Section("wall", wall);
    v("cylinder_degenerate_sigma", cylinder_degenerate_sigma,
      "a scan's cylinder residuals give no information along directions they locate its "
      "position to worse than this [m] (0: off)");
  }
};

}  // namespace tunnelsam

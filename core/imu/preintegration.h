// IMU preintegration between two keyframes, GTSAM 4.2 compatible (ManifoldPreintegration,
// Forster et al. 2017; conventions in docs/IMU.md of the shared docs):
// * deltas dR, dp, dv in the body frame at i, gravity and initial velocity excluded;
// * IntegrateInterval: the midpoint rule by default (VINS-Fusion's choice): each piece
//   between two samples (clipped to the keyframe times) integrates the mean of the linearly
//   interpolated samples over it, the acceleration rotated at the piece's middle; second
//   order in dt. `integration: hold` is GTSAM's zero-order hold (each sample held over
//   [t_k, t_k+1)), first order: it lags by dt/2, which on the simulator's point-sampled
//   200 Hz IMU is ~8 cm of axial error in 20 s with exact sensors (1.0-1.5 cm at 1000 Hz;
//   docs/ESTIMATOR.md). Across a dropout (bridge) the midpoint rule takes the samples on
//   both sides as one step; past the last sample, or with `hold`, the sample is held.
//   Integrate() is one held step; bias estimate subtracted first;
// * covariance of [dtheta, dp, dv] in NavState's retract chart
//   (dR Exp(dtheta), dp + dR dp_err, dv + dR dv_err), Sigma <- A Sigma A^T + B Sa/dt B^T +
//   C Sg/dt C^T;
// * bias Jacobians for first-order correction, and re-integration from the stored raw
//   samples when the gyro bias moves too far from the linearisation point (OKVIS does this;
//   VINS has it switched off).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/geometry/se3.h"
#include "core/io/csv.h"

namespace tunnelsam {

using Matrix9d = Eigen::Matrix<double, 9, 9>;
using Vector9d = Eigen::Matrix<double, 9, 1>;

// Continuous-time noise densities (Kalibr's imu.yaml names).
struct ImuNoise {
  double acc_noise = 2e-3;     // sigma_a [m/s^2/sqrt(Hz)]
  double gyro_noise = 1.7e-4;  // sigma_g [rad/s/sqrt(Hz)]
  double acc_walk = 3e-3;      // sigma_ba [m/s^3/sqrt(Hz)]
  double gyro_walk = 2e-5;     // sigma_bg [rad/s^2/sqrt(Hz)]
};

struct ImuBias {
  Eigen::Vector3d acc = Eigen::Vector3d::Zero();   // b_a [m/s^2]
  Eigen::Vector3d gyro = Eigen::Vector3d::Zero();  // b_g [rad/s]
};

struct ImuPreintegrationConfig {
  double max_gap = 0.05;                // a gap between samples longer than this is an error [s]
  double reintegrate_gyro_bias = 2e-3;  // re-integrate when |b_g - b_g,lin| exceeds [rad/s]
  // Samples beyond these are not measurements (a corrupt line: one gyro value of -1e308 made
  // the window allocate without bound); MEMS IMUs saturate at ~35 rad/s and ~16-200 g.
  double max_gyro = 100;    // [rad/s]
  double max_accel = 2000;  // [m/s^2]
  // A single-sample spike (a corrupt sample, a bit flip on the link) is dropped: a sample that
  // differs from the mean of its two neighbours by more than spike_gyro / spike_accel (any
  // axis) while the neighbours agree within half that. A body cannot do that within two
  // sample periods (10 rad/s in 5 ms is 2000 rad/s^2), and a step stays (its next sample
  // agrees with it). Left in, one gyro spike of 20 rad/s turned the window's attitude by 6 deg
  // for good and the estimate left its map (tests/solvers/estimator_fuzz_test.cc). The
  // estimator holds the newest sample back until the next one arrives. 0: off.
  double spike_gyro = 10;    // [rad/s]
  double spike_accel = 100;  // [m/s^2]
  // A dropout longer than max_gap but at most bridge_max_gap is bridged instead of being an
  // error (an error ends the odometry: every later interval from a keyframe before the gap
  // crosses it): one step over the gap (or over its share of an interval), the mean of the
  // samples on both sides (midpoint integration; the last one held with `hold`), whose noise
  // stands for an unknown deviation of the mean acceleration and angular rate over the gap
  // from that, of these standard deviations. On the simulated flights the largest such
  // deviation over 0.5 s is 0.87 m/s^2 and 1.05 rad/s (hard braking, 17 s flight; 0.49 and
  // 0.28 on the 60 s flight). Measured (docs/ESTIMATOR.md, Bad input;
  // bench/dropout_bench.sh): 0.5 s dropouts at five points of the 60 s flight (climb,
  // cruise, braking, the turn at the gate) keep the own-map cross-section within 0.5 cm RMSE,
  // 2.3 cm at the end of hard braking on the 17 s flight; holding the last sample instead
  // turned the body 50 deg where it turned 8 (braking), and the window diverged at the gate's
  // turn. 1.0 s at cruise diverged later in the flight either way, hence 0.6 s.
  double bridge_max_gap = 0.6;           // [s]; <= max_gap: never bridge
  double bridge_accel_sigma = 1.0;       // [m/s^2]
  double bridge_gyro_sigma = 1.0;        // [rad/s]
  std::string integration = "midpoint";  // midpoint | hold (see the top of this file)
  bool IsValid(std::string* why) const {
    if (integration != "midpoint" && integration != "hold") {
      if (why) *why = "imu: integration must be midpoint or hold";
      return false;
    }
    if (!(max_gap > 0 && reintegrate_gyro_bias > 0 && max_gyro > 0 && max_accel > 0)) {
      if (why) *why = "imu: max_gap, reintegrate_gyro_bias, max_gyro and max_accel must be > 0";
      return false;
    }
    if (!(spike_gyro >= 0 && spike_accel >= 0)) {
      if (why) *why = "imu: spike_gyro and spike_accel must be >= 0 (0: off)";
      return false;
    }
    if (!(bridge_max_gap >= 0 && bridge_accel_sigma > 0 && bridge_gyro_sigma > 0)) {
      if (why) *why = "imu: bridge_max_gap must be >= 0, the bridge sigmas > 0";
      return false;
    }
    return true;
  }
  template <class V>
  void Visit(V& v) {
    v("max_gap", max_gap, "longest accepted gap between IMU samples [s]");
    v("reintegrate_gyro_bias", reintegrate_gyro_bias,
      "re-integrate raw samples when the gyro bias moves more than this [rad/s]");
    v("max_gyro", max_gyro, "an IMU sample with a larger angular rate is skipped [rad/s]");
    v("max_accel", max_accel, "an IMU sample with a larger acceleration is skipped [m/s^2]");
    v("spike_gyro", spike_gyro,
      "a sample this far from its neighbours' mean while they agree is a spike, dropped [rad/s]");
    v("spike_accel", spike_accel, "the same for the accelerometer [m/s^2]");
    v("bridge_max_gap", bridge_max_gap,
      "IMU dropouts longer than max_gap up to this are bridged with the bridge sigmas [s]");
    v("bridge_accel_sigma", bridge_accel_sigma, "unknown acceleration over a bridged gap [m/s^2]");
    v("bridge_gyro_sigma", bridge_gyro_sigma, "unknown angular rate over a bridged gap [rad/s]");
    v("integration", integration,
      "midpoint (interpolated samples, second order) or hold (GTSAM's zero-order hold)");
  }
};

// A navigation state: pose, velocity in W.
struct NavState {
  Pose T_W_B;
  Eigen::Vector3d v_W = Eigen::Vector3d::Zero();
};

class ImuPreintegration {
 public:
  ImuPreintegration(const ImuNoise& noise, const ImuBias& bias_lin,
                    const ImuPreintegrationConfig& config = {});

  // One held measurement (bias not yet removed) over dt > 0 seconds. `bridge`: the sample is
  // held over a dropout, with the config's bridge sigmas instead of the sensor noise.
  void Integrate(const Eigen::Vector3d& acc, const Eigen::Vector3d& gyro, double dt,
                 bool bridge = false);
  // One midpoint step: acc and gyro are the measurements' means over the step (bias not yet
  // removed); the acceleration is rotated by the rotation at the step's middle.
  void IntegrateMidpoint(const Eigen::Vector3d& acc, const Eigen::Vector3d& gyro, double dt);
  // Seconds of bridged dropouts in this interval.
  double bridged() const { return bridged_; }

  // Integrates the samples covering [t_from, t_to) (config.integration): the pieces between
  // consecutive samples, the first from t_from, the last until t_to; under hold the sample
  // at or before t_from is held from t_from, every sample until the next one. Errors (naming the
  // sample) for duplicate or out-of-order stamps, gaps longer than max_gap (bridged up to
  // bridge_max_gap, see the config), no sample at or before t_from, or t_to <= t_from.
  Status IntegrateInterval(const std::vector<ImuSample>& samples, int64_t t_from_ns,
                           int64_t t_to_ns);

  // Re-integrates the stored raw samples with a new linearisation bias.
  void Reintegrate(const ImuBias& bias_lin);
  bool NeedsReintegration(const ImuBias& bias) const {
    return (bias.gyro - bias_lin_.gyro).norm() > config_.reintegrate_gyro_bias;
  }

  double dt() const { return dt_; }
  const Eigen::Matrix3d& delta_R() const { return dR_; }
  const Eigen::Vector3d& delta_p() const { return dp_; }
  const Eigen::Vector3d& delta_v() const { return dv_; }
  Matrix9d covariance() const;  // [rot, pos, vel], NavState chart at the current deltas
  const ImuBias& bias_lin() const { return bias_lin_; }
  const ImuNoise& noise() const { return noise_; }
  const Eigen::Matrix3d& d_R_d_bg() const { return dR_dbg_; }
  const Eigen::Matrix3d& d_p_d_ba() const { return dp_dba_; }
  const Eigen::Matrix3d& d_p_d_bg() const { return dp_dbg_; }
  const Eigen::Matrix3d& d_v_d_ba() const { return dv_dba_; }
  const Eigen::Matrix3d& d_v_d_bg() const { return dv_dbg_; }
  size_t num_samples() const { return raw_.size(); }

  // First-order bias-corrected deltas (GTSAM biasCorrectedDelta).
  void CorrectedDeltas(const ImuBias& bias, Eigen::Matrix3d* dR, Eigen::Vector3d* dp,
                       Eigen::Vector3d* dv) const;
  // State at j predicted from state i and the bias (gravity g_W = (0, 0, -9.81)).
  NavState Predict(const NavState& x_i, const ImuBias& bias) const;
  // GTSAM's ImuFactor error: [Log(R_j^T R^_j), R_j^T (p^_j - p_j), R_j^T (v^_j - v_j)].
  Vector9d Error(const NavState& x_i, const ImuBias& bias_i, const NavState& x_j) const;

 private:
  struct Raw {
    Eigen::Vector3d acc, gyro;
    double dt;
    double gap;  // > 0: a piece of a bridged dropout this long [s]
    bool midpoint;
  };
  void Reset();
  void Add(const Eigen::Vector3d& acc, const Eigen::Vector3d& gyro, double dt, double gap,
           bool midpoint);
  void Step(const Eigen::Vector3d& acc_meas, const Eigen::Vector3d& gyro_meas, double dt,
            double gap, bool midpoint);

  ImuNoise noise_;
  ImuBias bias_lin_;
  ImuPreintegrationConfig config_;
  std::vector<Raw> raw_;
  double dt_ = 0;
  double bridged_ = 0;  // seconds of bridged dropouts (kept by Reintegrate)
  Eigen::Matrix3d dR_;
  Eigen::Vector3d dp_, dv_;
  // Covariance of the errors expressed in frame i (e = blockdiag(dR) x chart error), which
  // makes each step a few 3x3 block products; covariance() rotates it back.
  Matrix9d cov_i_;
  Eigen::Matrix3d dR_dbg_, dp_dba_, dp_dbg_, dv_dba_, dv_dbg_;
};

}  // namespace tunnelsam

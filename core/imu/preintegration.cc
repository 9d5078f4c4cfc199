#include "core/imu/preintegration.h"

#include "core/common/gravity.h"
#include "core/geometry/so3.h"

namespace tunnelsam {

namespace {

// Exp(phi) and Jr(phi). Below |phi| = 0.01 rad (every sample of a MAV at 200 Hz) they share W
// and W^2, with series accurate to theta^6 (< 1e-12) instead of four trigonometric calls.
void ExpAndRightJacobian(const Eigen::Vector3d& phi, Eigen::Matrix3d* E, Eigen::Matrix3d* Jr) {
  const double t2 = phi.squaredNorm();
  if (t2 < 1e-4) {
    const Eigen::Matrix3d W = so3::Hat(phi), W2 = W * W;
    const double a1 = 1 - t2 / 6 + t2 * t2 / 120, b1 = 0.5 - t2 / 24 + t2 * t2 / 720;
    const double d1 = 1.0 / 6 - t2 / 120 + t2 * t2 / 5040;
    *E = Eigen::Matrix3d::Identity() + a1 * W + b1 * W2;
    *Jr = Eigen::Matrix3d::Identity() - b1 * W + d1 * W2;
  } else {
    *E = so3::Exp(phi);
    *Jr = so3::RightJacobian(phi);
  }
}

}  // namespace

ImuPreintegration::ImuPreintegration(const ImuNoise& noise, const ImuBias& bias_lin,
                                     const ImuPreintegrationConfig& config)
    : noise_(noise), bias_lin_(bias_lin), config_(config) {
  Reset();
}

void ImuPreintegration::Reset() {
  dt_ = 0;
  dR_.setIdentity();
  dp_.setZero();
  dv_.setZero();
  cov_i_.setZero();
  dR_dbg_.setZero();
  dp_dba_.setZero();
  dp_dbg_.setZero();
  dv_dba_.setZero();
  dv_dbg_.setZero();
}

void ImuPreintegration::Integrate(const Eigen::Vector3d& acc, const Eigen::Vector3d& gyro,
                                  double dt, bool bridge) {
  Add(acc, gyro, dt, bridge ? dt : 0, false);
}

void ImuPreintegration::IntegrateMidpoint(const Eigen::Vector3d& acc, const Eigen::Vector3d& gyro,
                                          double dt) {
  Add(acc, gyro, dt, 0, true);
}

void ImuPreintegration::Add(const Eigen::Vector3d& acc, const Eigen::Vector3d& gyro, double dt,
                            double gap, bool midpoint) {
  raw_.push_back({acc, gyro, dt, gap, midpoint});
  if (gap > 0) bridged_ += dt;
  Step(acc, gyro, dt, gap, midpoint);
}

void ImuPreintegration::Step(const Eigen::Vector3d& acc_meas, const Eigen::Vector3d& gyro_meas,
                             double dt, double gap, bool midpoint) {
  const Eigen::Vector3d a = acc_meas - bias_lin_.acc;
  const Eigen::Vector3d w = gyro_meas - bias_lin_.gyro;
  const Eigen::Vector3d phi = w * dt;
  Eigen::Matrix3d dRk, Jr;
  ExpAndRightJacobian(phi, &dRk, &Jr);
  // The rotation the acceleration is taken in: before the step (hold) or at its middle
  // (midpoint), with its bias Jacobian.
  Eigen::Matrix3d Rm = dR_, Rm_dbg = dR_dbg_;
  if (midpoint) {
    Eigen::Matrix3d Eh, Jh;
    ExpAndRightJacobian(0.5 * phi, &Eh, &Jh);
    Rm = dR_ * Eh;
    Rm_dbg = Eh.transpose() * dR_dbg_ - Jh * (0.5 * dt);
  }
  const Eigen::Vector3d Ra = Rm * a;  // acceleration in frame i
  const double dt2 = dt * dt;

  // Covariance, propagated in frame i (errors e = dR * chart error; see cov_i_ in the
  // header): there the transition is [[I,0,0],[-[Ra]x dt^2/2, I, I dt],[-[Ra]x dt, 0, I]],
  // the accelerometer noise enters isotropically, the gyro noise through dR_new Jr. This is
  // the same covariance as GTSAM's A Sigma A^T + B Sa B^T + C Sg C^T in NavState's chart,
  // computed with 3x3 blocks instead of 9x9 products.
  {
    using M3 = Eigen::Matrix3d;
    const M3 K = -so3::Hat(Ra) * dt;  // d(v)/d(theta)
    const M3 Kp = 0.5 * dt * K;       // d(p)/d(theta)
    const M3 Stt = cov_i_.block<3, 3>(0, 0), Stp = cov_i_.block<3, 3>(0, 3),
             Stv = cov_i_.block<3, 3>(0, 6), Spp = cov_i_.block<3, 3>(3, 3),
             Spv = cov_i_.block<3, 3>(3, 6), Svv = cov_i_.block<3, 3>(6, 6);
    // Rows of (transition * S) for p and v.
    const M3 Xt = Kp * Stt + Stp.transpose() + dt * Stv.transpose();
    const M3 Xp = Kp * Stp + Spp + dt * Spv.transpose();
    const M3 Xv = Kp * Stv + Spv + dt * Svv;
    const M3 Yt = K * Stt + Stv.transpose();
    const M3 Yv = K * Stv + Svv;
    const M3 G = dR_ * dRk * Jr;  // gyro noise into frame i
    // A bridged dropout of length T = gap: an unknown acceleration a (gyro rate w) of sigma s
    // held over it adds s^2 T^2 to the velocity (rotation) variance. A piece of it (dt < T:
    // the gap spans keyframes, each interval integrates its share) adds s^2 T dt, as white
    // noise of density s^2 T does, so that the pieces add up to the whole gap's s^2 T^2 (one
    // step: s^2 dt^2); their correlation is not represented.
    const bool bridge = gap > 0;
    const double qa = bridge ? config_.bridge_accel_sigma * config_.bridge_accel_sigma * gap / dt
                             : noise_.acc_noise * noise_.acc_noise / dt;
    const double qg = bridge ? config_.bridge_gyro_sigma * config_.bridge_gyro_sigma * gap / dt
                             : noise_.gyro_noise * noise_.gyro_noise / dt;
    const M3 I = M3::Identity();
    cov_i_.block<3, 3>(0, 0) = Stt + (qg * dt2) * G * G.transpose();
    cov_i_.block<3, 3>(0, 3) = Stt * Kp.transpose() + Stp + dt * Stv;
    cov_i_.block<3, 3>(0, 6) = Stt * K.transpose() + Stv;
    cov_i_.block<3, 3>(3, 3) = Xt * Kp.transpose() + Xp + dt * Xv + (qa * 0.25 * dt2 * dt2) * I;
    cov_i_.block<3, 3>(3, 6) = Xt * K.transpose() + Xv + (qa * 0.5 * dt2 * dt) * I;
    cov_i_.block<3, 3>(6, 6) = Yt * K.transpose() + Yv + (qa * dt2) * I;
    cov_i_.block<3, 3>(3, 0) = cov_i_.block<3, 3>(0, 3).transpose();
    cov_i_.block<3, 3>(6, 0) = cov_i_.block<3, 3>(0, 6).transpose();
    cov_i_.block<3, 3>(6, 3) = cov_i_.block<3, 3>(3, 6).transpose();
  }

  // Bias Jacobians (GTSAM ManifoldPreintegration::update), with the rotation the acceleration
  // is taken in (Rm) and its d/d_bg; d_R_d_bg itself advances last.
  const Eigen::Matrix3d D_acc_bg = -so3::Hat(Ra) * Rm * Rm_dbg;
  dp_dba_ += dv_dba_ * dt - 0.5 * Rm * dt2;
  dp_dbg_ += dv_dbg_ * dt + 0.5 * D_acc_bg * dt2;
  dv_dba_ += -Rm * dt;
  dv_dbg_ += D_acc_bg * dt;
  dR_dbg_ = dRk.transpose() * dR_dbg_ - Jr * dt;

  // Deltas: position and velocity with the rotation before the update.
  dp_ += dv_ * dt + 0.5 * Ra * dt2;
  dv_ += Ra * dt;
  dR_ = dR_ * dRk;
  dt_ += dt;
}

Matrix9d ImuPreintegration::covariance() const {
  // Back from frame i to NavState's chart at the current deltas: rotate every block by dR^T.
  Matrix9d S;
  const Eigen::Matrix3d RT = dR_.transpose();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      S.block<3, 3>(3 * r, 3 * c) = RT * cov_i_.block<3, 3>(3 * r, 3 * c) * dR_;
    }
  }
  return S;
}

Status ImuPreintegration::IntegrateInterval(const std::vector<ImuSample>& s, int64_t t_from,
                                            int64_t t_to) {
  if (t_to <= t_from) {
    return Status::Error("IMU interval: end " + std::to_string(t_to) + " ns is not after start " +
                         std::to_string(t_from) + " ns");
  }
  // Last sample at or before t_from.
  size_t k = 0;
  for (size_t i = 1; i < s.size(); ++i) {
    if (s[i].t_ns <= s[i - 1].t_ns) {
      return Status::Error(
          "IMU sample " + std::to_string(i) + ": timestamp " + std::to_string(s[i].t_ns) +
          (s[i].t_ns == s[i - 1].t_ns ? " duplicates" : " is before") + " the previous one");
    }
  }
  while (k + 1 < s.size() && s[k + 1].t_ns <= t_from) ++k;
  if (s.empty() || s[k].t_ns > t_from) {
    return Status::Error("IMU interval: no sample at or before the start " +
                         std::to_string(t_from) + " ns");
  }
  const int64_t max_gap_ns = static_cast<int64_t>(config_.max_gap * 1e9);
  const bool midpoint = config_.integration != "hold";
  for (; k < s.size() && s[k].t_ns < t_to; ++k) {
    const int64_t a = std::max(s[k].t_ns, t_from);
    const int64_t next = k + 1 < s.size() ? s[k + 1].t_ns : t_to;
    if (k + 1 >= s.size() && t_to - s[k].t_ns > max_gap_ns) {
      return Status::Error("IMU interval: data end at " + std::to_string(s[k].t_ns) +
                           " ns, before the interval end " + std::to_string(t_to) + " ns");
    }
    const bool gap = next - s[k].t_ns > max_gap_ns;
    const double gap_s = gap ? (next - s[k].t_ns) * 1e-9 : 0.0;  // the whole dropout
    if (gap && (next - s[k].t_ns) * 1e-9 > config_.bridge_max_gap) {
      return Status::Error("IMU sample " + std::to_string(k) + ": gap of " +
                           std::to_string((next - s[k].t_ns) * 1e-9) +
                           " s after t=" + std::to_string(s[k].t_ns) + " ns exceeds max_gap " +
                           std::to_string(config_.max_gap) + " s and bridge_max_gap " +
                           std::to_string(config_.bridge_max_gap) + " s");
    }
    const int64_t b = std::min(next, t_to);
    if (b <= a) continue;
    if (midpoint && k + 1 < s.size()) {
      // Linear between samples k and k+1: the mean over [a, b] is the value at its middle.
      // (Offsets in integer ns first: epoch time stamps do not fit a double's 53 bits.)
      // Across a dropout too, as one step with the bridge's noise: the samples on both
      // sides bound what the robot did in between better than the last one held.
      const double f = 0.5 * static_cast<double>((a - s[k].t_ns) + (b - s[k].t_ns)) /
                       static_cast<double>(next - s[k].t_ns);
      Add(s[k].acc + f * (s[k + 1].acc - s[k].acc), s[k].gyro + f * (s[k + 1].gyro - s[k].gyro),
          (b - a) * 1e-9, gap_s, true);
    } else {
      Add(s[k].acc, s[k].gyro, (b - a) * 1e-9, gap_s, false);
    }
  }
  return Status::Ok();
}

void ImuPreintegration::Reintegrate(const ImuBias& bias_lin) {
  bias_lin_ = bias_lin;
  Reset();
  for (const Raw& r : raw_) Step(r.acc, r.gyro, r.dt, r.gap, r.midpoint);
}

void ImuPreintegration::CorrectedDeltas(const ImuBias& bias, Eigen::Matrix3d* dR,
                                        Eigen::Vector3d* dp, Eigen::Vector3d* dv) const {
  const Eigen::Vector3d dba = bias.acc - bias_lin_.acc, dbg = bias.gyro - bias_lin_.gyro;
  *dR = dR_ * so3::Exp<double>(dR_dbg_ * dbg);
  *dp = dp_ + dp_dba_ * dba + dp_dbg_ * dbg;
  *dv = dv_ + dv_dba_ * dba + dv_dbg_ * dbg;
}

NavState ImuPreintegration::Predict(const NavState& x, const ImuBias& bias) const {
  Eigen::Matrix3d dR;
  Eigen::Vector3d dp, dv;
  CorrectedDeltas(bias, &dR, &dp, &dv);
  const Eigen::Matrix3d Ri = x.T_W_B.R();
  const Eigen::Vector3d g = GravityW();
  NavState out;
  out.T_W_B = Pose(Eigen::Quaterniond(Ri * dR).normalized(),
                   x.T_W_B.p + x.v_W * dt_ + 0.5 * g * dt_ * dt_ + Ri * dp);
  out.v_W = x.v_W + g * dt_ + Ri * dv;
  return out;
}

Vector9d ImuPreintegration::Error(const NavState& xi, const ImuBias& bi, const NavState& xj) const {
  const NavState p = Predict(xi, bi);
  const Eigen::Quaterniond qjT = xj.T_W_B.q.conjugate();
  Vector9d e;
  e.head<3>() = so3::LogQuat(qjT * p.T_W_B.q);
  e.segment<3>(3) = qjT * (p.T_W_B.p - xj.T_W_B.p);
  e.tail<3>() = qjT * (p.v_W - xj.v_W);
  return e;
}

}  // namespace tunnelsam

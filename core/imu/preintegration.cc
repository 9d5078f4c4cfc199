#include "core/imu/preintegration.h"

#include "core/common/gravity.h"
#include "core/geometry/so3.h"

namespace tunnelsam {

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
  cov_.setZero();
  dR_dbg_.setZero();
  dp_dba_.setZero();
  dp_dbg_.setZero();
  dv_dba_.setZero();
  dv_dbg_.setZero();
}

void ImuPreintegration::Integrate(const Eigen::Vector3d& acc, const Eigen::Vector3d& gyro,
                                  double dt) {
  raw_.push_back({acc, gyro, dt});
  Step(acc, gyro, dt);
}

void ImuPreintegration::Step(const Eigen::Vector3d& acc_meas, const Eigen::Vector3d& gyro_meas,
                             double dt) {
  const Eigen::Vector3d a = acc_meas - bias_lin_.acc;
  const Eigen::Vector3d w = gyro_meas - bias_lin_.gyro;
  const Eigen::Vector3d phi = w * dt;
  const Eigen::Matrix3d dRk = so3::Exp(phi);
  const Eigen::Matrix3d dRkT = dRk.transpose();
  const Eigen::Matrix3d Jr = so3::RightJacobian(phi);
  const Eigen::Matrix3d Ra = dR_ * so3::Hat(a);  // R [a]x with R the rotation before the step
  const double dt2 = dt * dt;

  // Covariance in the chart at the updated deltas (derivation in docs/IMU_PREINTEGRATION.md).
  Matrix9d A = Matrix9d::Zero();
  A.block<3, 3>(0, 0) = dRkT;
  A.block<3, 3>(3, 0) = -0.5 * dRkT * so3::Hat(a) * dt2;
  A.block<3, 3>(3, 3) = dRkT;
  A.block<3, 3>(3, 6) = dRkT * dt;
  A.block<3, 3>(6, 0) = -dRkT * so3::Hat(a) * dt;
  A.block<3, 3>(6, 6) = dRkT;
  Eigen::Matrix<double, 9, 3> B = Eigen::Matrix<double, 9, 3>::Zero(), C = B;
  B.block<3, 3>(3, 0) = 0.5 * dRkT * dt2;
  B.block<3, 3>(6, 0) = dRkT * dt;
  C.block<3, 3>(0, 0) = Jr * dt;
  const double qa = noise_.acc_noise * noise_.acc_noise / dt;
  const double qg = noise_.gyro_noise * noise_.gyro_noise / dt;
  cov_ = A * cov_ * A.transpose() + qa * B * B.transpose() + qg * C * C.transpose();

  // Bias Jacobians (GTSAM ManifoldPreintegration::update), with the old rotation and the old
  // d_R_d_bg.
  const Eigen::Matrix3d D_acc_bg = -Ra * dR_dbg_;
  dp_dba_ += dv_dba_ * dt - 0.5 * dR_ * dt2;
  dp_dbg_ += dv_dbg_ * dt + 0.5 * D_acc_bg * dt2;
  dv_dba_ += -dR_ * dt;
  dv_dbg_ += D_acc_bg * dt;
  dR_dbg_ = dRkT * dR_dbg_ - Jr * dt;

  // Deltas: position and velocity with the rotation before the update.
  dp_ += dv_ * dt + 0.5 * dR_ * a * dt2;
  dv_ += dR_ * a * dt;
  dR_ = dR_ * dRk;
  dt_ += dt;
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
  for (; k < s.size() && s[k].t_ns < t_to; ++k) {
    const int64_t a = std::max(s[k].t_ns, t_from);
    const int64_t next = k + 1 < s.size() ? s[k + 1].t_ns : t_to;
    if (k + 1 >= s.size() && t_to - s[k].t_ns > max_gap_ns) {
      return Status::Error("IMU interval: data end at " + std::to_string(s[k].t_ns) +
                           " ns, before the interval end " + std::to_string(t_to) + " ns");
    }
    if (next - s[k].t_ns > max_gap_ns) {
      return Status::Error("IMU sample " + std::to_string(k) + ": gap of " +
                           std::to_string((next - s[k].t_ns) * 1e-9) +
                           " s after t=" + std::to_string(s[k].t_ns) + " ns exceeds max_gap " +
                           std::to_string(config_.max_gap) + " s");
    }
    const int64_t b = std::min(next, t_to);
    if (b > a) Integrate(s[k].acc, s[k].gyro, (b - a) * 1e-9);
  }
  return Status::Ok();
}

void ImuPreintegration::Reintegrate(const ImuBias& bias_lin) {
  bias_lin_ = bias_lin;
  Reset();
  for (const Raw& r : raw_) Step(r.acc, r.gyro, r.dt);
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

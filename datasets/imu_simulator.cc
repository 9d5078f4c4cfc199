#include "datasets/imu_simulator.h"

#include <cmath>
#include <random>

namespace tunnelsam {

Status SimulateImu(const Trajectory& traj, const ImuCalibration& calib, const ImuSimConfig& c,
                   uint64_t seed, int64_t t0_ns,
                   const std::function<Status(const ImuSample&, const GroundTruthState&)>& sink) {
  std::string why;
  if (!c.IsValid(&why)) return Status::Error(why);
  if (!(calib.update_rate > 0)) return Status::Error("imu: update_rate must be > 0");
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n01(0, 1);
  auto gauss3 = [&]() { return Eigen::Vector3d(n01(rng), n01(rng), n01(rng)); };
  const double dt = 1.0 / calib.update_rate;
  const double s = c.noise_scale;
  const double sa = s * calib.accelerometer_noise_density / std::sqrt(dt);
  const double sg = s * calib.gyroscope_noise_density / std::sqrt(dt);
  const double sba = s * calib.accelerometer_random_walk * std::sqrt(dt);
  const double sbg = s * calib.gyroscope_random_walk * std::sqrt(dt);
  Eigen::Vector3d ba = s * c.initial_bias_acc * gauss3();
  Eigen::Vector3d bg = s * c.initial_bias_gyro * gauss3();
  const int64_t n = static_cast<int64_t>(std::floor(traj.duration() * calib.update_rate + 1e-9));
  for (int64_t k = 0; k <= n; ++k) {
    const int64_t t_ns = t0_ns + std::llround(k * 1e9 / calib.update_rate);
    const double t = (t_ns - t0_ns) * 1e-9;
    const MavState x = traj.At(t);
    ImuSample m;
    m.t_ns = t_ns;
    m.gyro = x.omega_B + bg + sg * gauss3();
    m.acc = x.specific_force_B + ba + sa * gauss3();
    GroundTruthState g;
    g.t_ns = t_ns;
    g.T_W_B = x.T_W_B;
    g.v_W = x.v_W;
    g.bg = bg;
    g.ba = ba;
    TS_RETURN_IF_ERROR(sink(m, g));
    ba += sba * gauss3();
    bg += sbg * gauss3();
  }
  return Status::Ok();
}

}  // namespace tunnelsam

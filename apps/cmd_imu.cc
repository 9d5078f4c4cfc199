// `tunnelsam imu preintegrate` (GTSAM-comparable deltas of one segment) and
// `tunnelsam imu init` (static initialisation report).
#include <spdlog/spdlog.h>

#include <iostream>
#include <nlohmann/json.hpp>

#include "apps/commands.h"
#include "core/imu/preintegration.h"
#include "core/io/dataset.h"
#include "frontends/imu/static_initializer.h"

namespace tunnelsam::app {
namespace {

struct PreintOptions {
  std::string imu;
  int64_t from = 0, to = 0;
  std::vector<double> bias_acc{0, 0, 0}, bias_gyro{0, 0, 0};
  double acc_noise = 2e-3, gyro_noise = 1.7e-4;
  bool json = false;
};

std::vector<double> RowMajor(const Eigen::MatrixXd& m) {
  std::vector<double> v;
  for (int r = 0; r < m.rows(); ++r) {
    for (int c = 0; c < m.cols(); ++c) v.push_back(m(r, c));
  }
  return v;
}

int RunPreintegrate(const PreintOptions& o) {
  std::vector<ImuSample> all;
  if (Status st = ReadImuCsv(o.imu, &all); !st.ok()) return spdlog::error("{}", st.message()), 2;
  // Samples with stamps in [from, to), each held until the next sample's stamp, the last
  // one until `to`.
  std::vector<ImuSample> s;
  for (const ImuSample& m : all) {
    if (m.t_ns >= o.from && m.t_ns < o.to) s.push_back(m);
  }
  if (s.empty()) {
    spdlog::error("{}: no samples with stamps in [{}, {}) ns", o.imu, o.from, o.to);
    return 2;
  }
  ImuNoise noise;
  noise.acc_noise = o.acc_noise;
  noise.gyro_noise = o.gyro_noise;
  ImuBias b;
  b.acc = Eigen::Vector3d(o.bias_acc[0], o.bias_acc[1], o.bias_acc[2]);
  b.gyro = Eigen::Vector3d(o.bias_gyro[0], o.bias_gyro[1], o.bias_gyro[2]);
  ImuPreintegrationConfig cfg;
  cfg.max_gap = 1e9;  // the tool integrates what it is given; gaps are the caller's choice
  ImuPreintegration pim(noise, b, cfg);
  if (Status st = pim.IntegrateInterval(s, s.front().t_ns, o.to); !st.ok()) {
    return spdlog::error("{}: {}", o.imu, st.message()), 2;
  }
  const Eigen::Quaterniond q(pim.delta_R());
  nlohmann::json j;
  j["dt"] = pim.dt();
  j["samples"] = pim.num_samples();
  j["delta_R"] = RowMajor(pim.delta_R());
  j["delta_q_wxyz"] = {q.w(), q.x(), q.y(), q.z()};
  j["delta_p"] = {pim.delta_p().x(), pim.delta_p().y(), pim.delta_p().z()};
  j["delta_v"] = {pim.delta_v().x(), pim.delta_v().y(), pim.delta_v().z()};
  j["covariance"] = RowMajor(pim.covariance());
  j["d_R_d_bg"] = RowMajor(pim.d_R_d_bg());
  j["d_p_d_ba"] = RowMajor(pim.d_p_d_ba());
  j["d_p_d_bg"] = RowMajor(pim.d_p_d_bg());
  j["d_v_d_ba"] = RowMajor(pim.d_v_d_ba());
  j["d_v_d_bg"] = RowMajor(pim.d_v_d_bg());
  if (o.json) {
    std::cout << j.dump(2) << std::endl;
  } else {
    std::printf("%zu samples over %.6f s\n  delta_q (wxyz) %.9f %.9f %.9f %.9f\n",
                pim.num_samples(), pim.dt(), q.w(), q.x(), q.y(), q.z());
    std::printf("  delta_p %.9f %.9f %.9f\n  delta_v %.9f %.9f %.9f\n", pim.delta_p().x(),
                pim.delta_p().y(), pim.delta_p().z(), pim.delta_v().x(), pim.delta_v().y(),
                pim.delta_v().z());
    std::printf("  sigma [rot, pos, vel] diag sqrt: ");
    for (int i = 0; i < 9; ++i) std::printf("%.3e ", std::sqrt(pim.covariance()(i, i)));
    std::printf("\n");
  }
  return 0;
}

int RunInit(const std::string& path, const GlobalOptions& g) {
  Dataset d;
  if (Status st = OpenDataset(path, &d); !st.ok()) return spdlog::error("{}", st.message()), 2;
  if (!d.has_imu()) return spdlog::error("{}: no IMU data (mav0/imu0/data.csv)", path), 2;
  StaticInitResult r;
  if (Status st = FindStaticInit(d.imu, g.config.static_init, &r); !st.ok()) {
    return spdlog::error("{}: {}", path, st.message()), 1;
  }
  std::printf("still from %.3f s to %.3f s (%zu samples)\n", r.t_begin_ns * 1e-9, r.t_end_ns * 1e-9,
              r.samples);
  std::printf("  roll %.4f deg, pitch %.4f deg (yaw unobservable, set to 0)\n", r.roll * 180 / M_PI,
              r.pitch * 180 / M_PI);
  std::printf("  gyro bias %.6f %.6f %.6f rad/s\n", r.gyro_bias.x(), r.gyro_bias.y(),
              r.gyro_bias.z());
  std::printf("  |mean acc| - g = %.4f m/s^2 (accelerometer bias along gravity, not separable)\n",
              r.gravity_error);
  std::printf("  std dev acc %.4f gyro %.5f\n", r.acc_std.maxCoeff(), r.gyro_std.maxCoeff());
  if (!d.groundtruth.empty()) {
    // Compare with the ground truth in the middle of the still interval.
    const int64_t mid = (r.t_begin_ns + r.t_end_ns) / 2;
    const GroundTruthState* best = &d.groundtruth.front();
    for (const auto& s : d.groundtruth) {
      if (std::abs(s.t_ns - mid) < std::abs(best->t_ns - mid)) best = &s;
    }
    const Eigen::Matrix3d R = best->T_W_B.R();
    const double roll = std::atan2(R(2, 1), R(2, 2)), pitch = std::asin(-R(2, 0));
    std::printf("  vs ground truth: roll %+.4f deg, pitch %+.4f deg, gyro bias %.2e rad/s\n",
                (r.roll - roll) * 180 / M_PI, (r.pitch - pitch) * 180 / M_PI,
                (r.gyro_bias - best->bg).norm());
  }
  return 0;
}

}  // namespace

void RegisterImu(CLI::App& app, GlobalOptions& g) {
  auto* imu = app.add_subcommand("imu", "IMU tools: preintegrate a segment, static initialisation");
  imu->require_subcommand(1);
  auto* pre = imu->add_subcommand(
      "preintegrate", "Preintegrate [from, to) of an EuRoC imu0/data.csv (GTSAM conventions)");
  auto o = std::make_shared<PreintOptions>();
  pre->add_option("--imu", o->imu, "EuRoC IMU CSV")->required();
  pre->add_option("--from", o->from, "start [ns]")->required();
  pre->add_option("--to", o->to, "end [ns]")->required();
  pre->add_option("--bias-acc", o->bias_acc, "ax,ay,az [m/s^2]")->delimiter(',')->expected(3);
  pre->add_option("--bias-gyro", o->bias_gyro, "gx,gy,gz [rad/s]")->delimiter(',')->expected(3);
  pre->add_option("--acc-noise", o->acc_noise, "sigma_a [m/s^2/sqrt(Hz)]")->capture_default_str();
  pre->add_option("--gyro-noise", o->gyro_noise, "sigma_g [rad/s/sqrt(Hz)]")->capture_default_str();
  pre->add_flag("--json", o->json, "JSON output");
  pre->callback([&g, o] { g.exit_code = RunPreintegrate(*o); });
  auto* init = imu->add_subcommand(
      "init", "Static initialisation (gravity direction, gyro bias) of a dataset");
  auto path = std::make_shared<std::string>();
  init->add_option("dataset", *path, "dataset folder")->required();
  init->callback([&g, path] { g.exit_code = RunInit(*path, g); });
}

}  // namespace tunnelsam::app

// IMU preintegration cost per sample, and ImuFactor evaluation with Jacobians (targets:
// <= 100 ns per sample, <= 5 us per evaluation).
#include <memory>
#include <random>

#include "bench/bench_util.h"
#include "core/geometry/so3.h"
#include "core/imu/preintegration.h"
#include "factors/bias_random_walk_factor.h"
#include "factors/imu_factor.h"

using namespace tunnelsam;

int main() {
  std::printf("tunnelsam IMU benchmark on %s (one thread)\n", bench::MachineDescription().c_str());
  std::mt19937_64 rng(1);
  std::normal_distribution<double> n(0, 1);
  std::vector<Eigen::Vector3d> acc, gyro;
  for (int i = 0; i < 4096; ++i) {
    acc.push_back(Eigen::Vector3d(0.3 * n(rng), 0.3 * n(rng), 9.81 + 0.3 * n(rng)));
    gyro.push_back(Eigen::Vector3d(0.2 * n(rng), 0.2 * n(rng), 0.2 * n(rng)));
  }
  ImuPreintegration pim(ImuNoise{}, ImuBias{});
  // Keyframe-sized segments (20 samples = 0.1 s at 200 Hz), restarted as a window would.
  bench::Measure(
      "ImuPreintegration::Integrate (per sample)",
      [&](int i) {
        if (i % 20 == 0) pim = ImuPreintegration(ImuNoise{}, ImuBias{});
        pim.Integrate(acc[i & 4095], gyro[i & 4095], 0.005);
      },
      400, 100);
  ImuPreintegration seg(ImuNoise{}, ImuBias{});
  for (int i = 0; i < 20; ++i) seg.Integrate(acc[i], gyro[i], 0.005);
  std::unique_ptr<ceres::CostFunction> f(ImuFactor::Create(seg));
  double pi[7] = {0, 0, 0, 0, 0, 0, 1}, pj[7] = {0.1, 0, 0.05, 0, 0, 0.01, 1}, vi[3] = {1, 0, 0},
         vj[3] = {1, 0.1, 0}, bi[6] = {0.01, 0, 0, 0, 0.001, 0};
  Eigen::Map<Eigen::Quaterniond> qj(pj + 3);
  qj.normalize();
  const double* params[5] = {pi, vi, bi, pj, vj};
  double r[9], J0[9 * 7], J1[9 * 3], J2[9 * 6], J3[9 * 7], J4[9 * 3];
  double* jac[5] = {J0, J1, J2, J3, J4};
  volatile double sink = 0;
  bench::Measure("ImuFactor::Evaluate (residual only)", [&](int) {
    f->Evaluate(params, r, nullptr);
    sink = sink + r[0];
  });
  bench::Measure("ImuFactor::Evaluate (analytic, with Jacobians)", [&](int) {
    f->Evaluate(params, r, jac);
    sink = sink + J0[0];
  });
  std::unique_ptr<ceres::CostFunction> fa(ImuFactor::CreateAutoDiff(seg));
  bench::Measure("ImuFactor::Evaluate (autodiff, with Jacobians)", [&](int) {
    fa->Evaluate(params, r, jac);
    sink = sink + J0[0];
  });
  std::unique_ptr<ceres::CostFunction> b(BiasRandomWalkFactor::Create(0.1, ImuNoise{}));
  const double* bp[2] = {bi, bi};
  double rb[6], B0[36], B1[36];
  double* bj[2] = {B0, B1};
  bench::Measure("BiasRandomWalkFactor::Evaluate (with Jacobians)", [&](int) {
    b->Evaluate(bp, rb, bj);
    sink = sink + B0[0];
  });
  return 0;
}

// A simulated flight for tests: scene of a preset, planned trajectory, the built-in rig.
#pragma once

#include <gtest/gtest.h>

#include <memory>
#include <string>

#include "core/geometry/so3.h"
#include "datasets/imu_simulator.h"
#include "datasets/scene.h"
#include "datasets/simulator.h"
#include "datasets/trajectory.h"
#include "frontends/lidar/scan_preprocessor.h"

namespace tunnelsam::test {

struct SimFlight {
  Scene scene;
  std::unique_ptr<Trajectory> traj;
  Rig rig;
  FlightSummary summary;
};

inline std::unique_ptr<SimFlight> MakeSimFlight(const std::string& preset, double duration,
                                                int seed = 1) {
  auto f = std::make_unique<SimFlight>();
  SceneConfig sc;
  EXPECT_TRUE(SceneConfig::FromPreset(preset, &sc).ok());
  EXPECT_TRUE(Scene::Build(sc, seed, &f->scene).ok());
  EXPECT_TRUE(
      PlanFlight(f->scene.spine(), duration, FlightConfig(), seed, &f->traj, &f->summary).ok());
  EXPECT_TRUE(LoadRig(BuiltinRigDir("penstock-quad"), &f->rig).ok());
  return f;
}

// The flight's IMU samples (default noise, seed 3).
inline std::vector<ImuSample> SimulateImuSamples(const SimFlight& f) {
  std::vector<ImuSample> imu;
  EXPECT_TRUE(SimulateImu(*f.traj, f.rig.imu, ImuSimConfig(), 3, 0,
                          [&](const ImuSample& m, const GroundTruthState&) {
                            imu.push_back(m);
                            return Status::Ok();
                          })
                  .ok());
  return imu;
}

// The lidar's true constant twist over [t, t + 0.1 s], in its frame at t (what de-skew needs).
inline ScanMotion TrueScanMotion(const Trajectory& traj, const LidarCalibration& lidar, double t) {
  const Pose T_B_L = lidar.T_lidar_imu.Inverse();
  const Pose d = (traj.At(t).T_W_B * T_B_L).Inverse() * (traj.At(t + 0.1).T_W_B * T_B_L);
  ScanMotion m;
  m.v_L = d.p / 0.1;
  m.omega_L = so3::LogQuat(d.q) / 0.1;
  return m;
}

// The same twist plus the lidar's true poses at `steps` evenly spaced times over the sweep.
inline ScanMotion TrueScanMotionSteps(const Trajectory& traj, const LidarCalibration& lidar,
                                      double t, int steps) {
  ScanMotion m = TrueScanMotion(traj, lidar, t);
  const Pose T_B_L = lidar.T_lidar_imu.Inverse();
  const Pose T_L0_W = (traj.At(t).T_W_B * T_B_L).Inverse();
  for (int k = 0; k <= steps; ++k) {
    const double tk = 0.1 * k / steps;
    const Pose d = T_L0_W * (traj.At(t + tk).T_W_B * T_B_L);
    m.steps.push_back({tk, d.q, d.p});
  }
  return m;
}

}  // namespace tunnelsam::test

// A simulated flight for tests: scene of a preset, planned trajectory, the built-in rig.
#pragma once

#include <gtest/gtest.h>

#include <memory>
#include <string>

#include "datasets/scene.h"
#include "datasets/simulator.h"
#include "datasets/trajectory.h"

namespace tunnelsam::test {

struct SimFlight {
  Scene scene;
  std::unique_ptr<Trajectory> traj;
  Rig rig;
  FlightSummary summary;
};

inline std::unique_ptr<SimFlight> MakeSimFlight(const std::string& preset, double duration) {
  auto f = std::make_unique<SimFlight>();
  SceneConfig sc;
  EXPECT_TRUE(SceneConfig::FromPreset(preset, &sc).ok());
  EXPECT_TRUE(Scene::Build(sc, 1, &f->scene).ok());
  EXPECT_TRUE(
      PlanFlight(f->scene.spine(), duration, FlightConfig(), 1, &f->traj, &f->summary).ok());
  EXPECT_TRUE(LoadRig(BuiltinRigDir("penstock-quad"), &f->rig).ok());
  return f;
}

}  // namespace tunnelsam::test

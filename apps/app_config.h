// The whole run configuration of the CLI: one section per module.
#pragma once

#include <string>

#include "apps/benchmark.h"
#include "core/config/config.h"
#include "core/imu/preintegration.h"
#include "core/map/knot_chain.h"
#include "core/map/tag_centreline.h"
#include "datasets/simulator.h"
#include "frontends/imu/static_initializer.h"
#include "frontends/lidar/end_wall.h"
#include "frontends/lidar/knot_fitter.h"
#include "frontends/lidar/scan_preprocessor.h"
#include "frontends/tags/tag_detector.h"
#include "solvers/estimator.h"
#include "solvers/factor_config.h"
#include "solvers/map_builder.h"
#include "solvers/tag_slam.h"

namespace tunnelsam::app {

struct Config {
  MapConfig map = EstimatorMapDefaults();            // map geometry (the estimator's: 1 m knots)
  InfoConfig info;                                   // dataset inspection
  SimulationConfig sim;                              // synthetic flights
  ImuPreintegrationConfig imu;                       // IMU preintegration
  StaticInitConfig static_init;                      // static initialisation
  LidarPreprocessConfig lidar;                       // scan preprocessing
  KnotFitConfig knots = EstimatorKnotFitDefaults();  // per-scan knot fits (chord: map.chord)
  EndWallConfig end_walls;             // end walls (gates) in the scans: axial measurements
  FactorsConfig factors;               // factor families of the graph (switches for ablations)
  MapBuilderConfig map_builder;        // growing the world map from per-scan knots
  WindowConfig window;                 // the sliding-window smoother
  BatchConfig batch;                   // the full batch
  KnotChainSigmas chain;               // knot chain smoothness (window and batch)
  EstimatorTagsConfig tunnel_tags;     // AprilTags in the tunnel estimator (odometry, batch)
  TagDetectorConfig tag_detector;      // AprilTag detection (libapriltag)
  TagSlamConfig tagslam;               // TagSLAM-compatible tag SLAM (gates, families, batch)
  BenchmarkConfig benchmark;           // the chapter-8 benchmark's tag estimate and gravity
  TagCentrelineConfig tag_centreline;  // the centreline from tag normals (thesis §8.3)

  bool IsValid(std::string* why) const {
    return map.IsValid(why) && info.IsValid(why) && sim.IsValid(why) && imu.IsValid(why) &&
           static_init.IsValid(why) && lidar.IsValid(why) && knots.IsValid(why) &&
           end_walls.IsValid(why) && factors.IsValid(why) && map_builder.IsValid(why) &&
           window.IsValid(why) && batch.IsValid(why) && chain.IsValid(why) &&
           tunnel_tags.IsValid(why) && tag_detector.IsValid(why) && tagslam.IsValid(why) &&
           benchmark.IsValid(why) && tag_centreline.IsValid(why);
  }
  template <class V>
  void Visit(V& v) {
    v.Section("map", map);
    v.Section("info", info);
    v.Section("sim", sim);
    v.Section("imu", imu);
    v.Section("static_init", static_init);
    v.Section("lidar", lidar);
    v.Section("knots", knots);
    v.Section("end_walls", end_walls);
    v.Section("factors", factors);
    v.Section("map_builder", map_builder);
    v.Section("window", window);
    v.Section("batch", batch);
    v.Section("chain", chain);
    v.Section("tunnel_tags", tunnel_tags);
    v.Section("tag_detector", tag_detector);
    v.Section("tagslam", tagslam);
    v.Section("benchmark", benchmark);
    v.Section("tag_centreline", tag_centreline);
  }
};

}  // namespace tunnelsam::app

// The lidar-inertial tunnel estimator (issue 6): a streaming API over the sliding-window
// smoother, and the full batch over everything it has seen.
//
// Per lidar scan (one keyframe per scan): the IMU predicts the keyframe state from the
// previous one and de-skews the scan (constant twist of the predicted motion over the
// sweep); the frontend preprocesses it and fits its tunnel knots; the map grows from them
// (ExtendMap); the window [N keyframes, their IMU factors, their cylinder residuals against
// the map's knots, the knot chain, the priors] is solved with bounded iterations and time,
// warm-started, re-associating points between rounds; then the oldest keyframe and the
// knots no window keyframe sees any more are marginalised into a dense prior (Marginalizer).
// Marginalised knots are frozen: they stay in the map; a revisit makes them variables again
// (from their frozen values, without their old information: the window is odometry, the
// batch closes the loop).
// Tags (with SetCameras and AddImage/AddTagDetections): see EstimatorTagsConfig.
// Initialisation: a still interval of the IMU (FindStaticInit) gives roll, pitch and the
// gyro bias; the world frame starts at the first keyframe with yaw 0.
#pragma once

#include <cstdint>
#include <deque>
#include <functional>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/imu/preintegration.h"
#include "core/io/calibration.h"
#include "core/io/image.h"
#include "core/io/tag_poses.h"
#include "core/map/knot_chain.h"
#include "factors/knot_chain_factor.h"
#include "factors/marginalization_prior_factor.h"
#include "frontends/imu/static_initializer.h"
#include "frontends/lidar/end_wall.h"
#include "frontends/lidar/knot_fitter.h"
#include "frontends/lidar/scan_preprocessor.h"
#include "frontends/tags/tag_detector.h"
#include "solvers/factor_builder.h"
#include "solvers/factor_config.h"
#include "solvers/map_builder.h"
#include "solvers/state_store.h"

namespace ceres {
class Problem;
}

namespace tunnelsam {

struct WindowConfig {
  int keyframes = 8;    // window length [keyframes]
  double max_span = 0;  // and at most this long [s] (0: no limit)
  // Per solve round. 7 since 2026-12-25 (4 before): 4 left the weakly determined directions
  // (axial placement, the tilt-bias pair) short of convergence every update, and that damping
  // was an unmodelled stiffness (24 seeds of the 60 s flight: world axial 36.4 -> 23.8 cm,
  // NEES 12.5 -> 5.0). 8-10 converge the inclination tail further but let single updates
  // move the window by ~5 cm at the gate and at the landing (docs/ESTIMATOR.md,
  // "Measured 2026-12-25 (2)").
  int max_iterations = 7;
  // Start each solve's Levenberg-Marquardt trust region where the previous solve's ended
  // (capped, never below Ceres' 1e4) instead of at Ceres' 1e4: the restarted radius damps the
  // weakly determined directions so that 4 iterations never converge them. On the 60 s
  // flights (12 seeds) it removes the map tears (3 of 12 without), halves the arc-length
  // error and the inclination error; with tags it needs their detections marginalised
  // (tags.marginalise_min_keyframes 0), otherwise the window with tags is worse (6 seeds of
  // the tags flight). docs/ESTIMATOR.md, "Solver options measured". A cap of 1e8 made the
  // 20 s flight's axial position jump by 8.5 cm at the gate.
  bool carry_trust_region = true;
  double max_initial_trust_region = 1e5;
  // Ceres' trust region strategy: "levenberg_marquardt" or "dogleg" (Powell's dogleg takes the
  // Gauss-Newton step whenever it fits inside the radius). Dogleg: no tear on the 12 seeds of
  // the 60 s flight, but axial steps of 10 cm on the 20 s flight (docs/ESTIMATOR.md).
  std::string trust_region_strategy = "levenberg_marquardt";
  // Ceres' max_trust_region_radius, also capping the initial radius (0: Ceres' default).
  double max_trust_region = 0;
  double max_solve_time = 1.0;   // per solve round [s]: only a safety bound; max_iterations
                                 // ends a solve (a binding time limit makes results load-dependent)
  int rounds = 1;                // solve rounds per scan, re-associating points between them
                                 // (every scan re-associates the whole window anyway)
  int max_points_per_scan = 80;  // cylinder residuals per keyframe
  // Each solve re-associates the newest keyframe's points with the map; an older keyframe
  // keeps its associations while neither its pose (a point at lidar max_range) nor a knot
  // they use moved by more than this since, and the map's ends are where they were [m]
  // (0: re-associate every keyframe every solve). A point past its segment's end by a
  // centimetre is off by ~a^2 / (2 r) = 0.03 mm (the segment's residual is clamped there).
  // 0.01: association 1.6 -> 0.8 ms per scan, but not the default: like every change it
  // moves the chaotic window by centimetres, and the tags test's take-off drift then exceeds
  // its bounds (docs/ESTIMATOR.md, "Latency: what buys it and what it costs").
  double reassociate_tolerance = 0;
  // Knot spacing of the per-scan fits [m] (0: map.chord). The map takes knots re-sampled
  // from the fitted chain at its own chord either way; knots.slab is in fit chords (with
  // 1.0 here and 0.5 m map knots, slab 0.5 keeps the fits' +-0.5 m point sets). 1.0: frontend
  // 7.7 -> 6.0 ms, same accuracy over 12 seeds, but the tags test fails (same document).
  double fit_chord = 0;
  double init_velocity_sigma = 0.05;  // prior on the first keyframe [m/s]
  double init_acc_bias_sigma = 0.05;  // [m/s^2]
  // Gyro bias prior [rad/s]; 0: what the still interval of the static initialisation measured
  // (its mean rate: white noise over its length T, sigma_g / sqrt(T), with the bias walk from
  // the interval to the first keyframe; 0.17 mrad/s for the simulated rig's 1 s). The former
  // fixed 2e-3 left the bias free to absorb the first map's rotation: an exact IMU's bias
  // came out 1 mrad/s off at take-off (straight tube), and over 24 seeds of the 60 s flight
  // world axial RMSE 35.2 -> 32.0 cm, NEES 20.8 -> 16.2 (docs/ESTIMATOR.md).
  double init_gyro_bias_sigma = 0;
  // A new knot's prior on its slide along the spine (KnotSlidePrior, the gauge a straight
  // tube leaves free) [m].
  double knot_prior_sigma = 0.25;
  // Zero-velocity updates (factors.zero_velocity): a keyframe whose IMU was still over
  // [t - zupt_window, sweep end] (static_init's thresholds) and whose predicted speed is
  // below zupt_max_speed gets v = 0 (sigma zupt_sigma). Only these tell a robot at rest in a
  // featureless tube that it is not sliding along the axis.
  double zupt_window = 0.5;  // [s]
  double zupt_sigma = 0.01;  // [m/s]
  // A multirotor cruising at constant velocity is as still to the IMU as one at rest: with
  // 1 m/s the 60 s flights took updates at up to 0.95 m/s (seed 4 tore its map after them);
  // 0.1 refused the final rest once the velocity had drifted to 0.11 m/s (seed 6).
  double zupt_max_speed = 0.3;  // [m/s]
  // ... and whose mean rotation rate (gyro minus its estimated bias) over that interval is at
  // most this [rad/s] (0: not tested). A steady turn passes the std-dev test: with it
  // untested, every one of seeds 1-4 of the 60 s flight took false updates (true speed
  // 0.12-0.25 m/s, turning at ~7 deg/s) at the take-off or at the gate.
  double zupt_max_rate = 0.01;
  // ... and whose mean specific force over that interval is gravity in the body frame (at
  // the predicted attitude) plus the estimated accelerometer bias, within this [m/s^2] (0: not
  // tested). A multirotor accelerating smoothly tilts into its thrust and its IMU stays as
  // still as at rest; without a yaw wobble nothing else told the two apart: on a straight-tube
  // flight without wobble (exact IMU) the first update came at 0.16 m/s and 0.16 m/s^2 of
  // true speed and acceleration, every later keyframe took one (the estimate's speed, held
  // at zero, stayed below zupt_max_speed) and the estimate stood still while the robot flew
  // 24 m. The residual at rest is the tilt-bias pair's error plus the interval's noise. Off by
  // default: it also refuses the updates in the first half second of the climb (0.1-0.7 m/s^2
  // of true acceleration), which were all that held the start, and without
  // factors.rest_gravity every 60 s flight then diverged; with both on, 0.05 ends the lock-in
  // (that flight 24 m -> 0.98 m RMSE) at the cost above (docs/ESTIMATOR.md, "Measured
  // 2026-12-24 (night)").
  double zupt_max_accel = 0;
  int observability_every = 5;  // marginal information of the newest pose every n-th scan (0 off)
  // A scan whose fitted knots have a median radial inlier fraction below this does not show
  // a circular tube (the model every factor assumes): a logged skip, not a wrong estimate.
  // Measured medians: 1.0 on center-hill, glen-canyon and straight (10th percentile 1.0), 0.51
  // in the rectangular corridor.
  double min_knot_inlier_fraction = 0.7;
  // Restart (VINS-Fusion and LIO-SAM restart too): after an IMU dropout longer than
  // imu.bridge_max_gap the next scan with IMU over its sweep is re-localised on the map
  // (docs/ESTIMATOR.md, "Restarts"): tilt from the IMU's mean
  // specific force over the sweep (within restart_max_accel of g) for the roll about the tube
  // axis, the scan's root knot aligned with the map's spine for the rest (its axis on the
  // map's tangent, the body's offset across the tube), the arc length and speed dead-reckoned
  // from the last keyframe. That keyframe joins the window under a pose and velocity prior
  // with these sigmas, linked to the keyframe before the dropout by the bias random walk
  // alone. false: the odometry ends at the dropout (an error).
  bool restart = true;
  // The same when the estimate was lost (left the tunnel or its map), from the newest keyframe
  // 2 s before the loss, the window dropped (its states followed the fault).
  // Off: that keyframe's speed is 2 s old, and on the 17 s flight (a 0.5 s spike of 20 m/s^2
  // while the robot accelerated from 0 to 3.4 m/s) the restart took 0 m/s, fell 1.4 m behind
  // at once and 10 m by the end, and its scans bent the map: an estimate that is wrong
  // without saying so, where ending says it (docs/ESTIMATOR.md, "Restarts").
  bool restart_after_loss = false;
  // Keyframes in a row none of whose points associates with the map (0: not tested): the
  // estimate is off its own map (beyond its end, where the map cannot grow), and the IMU alone
  // carries it. It is given up like one that left the tunnel.
  int max_blind_keyframes = 20;
  int max_restarts = 5;                 // per run; the next one ends the odometry
  double restart_axial_sigma = 0.5;     // [m], plus restart_velocity_sigma x the time lost
  double restart_cross_sigma = 0.02;    // across the tube [m]
  double restart_roll_sigma = 0.05;     // about the tube axis [rad] (gravity: lateral acceleration)
  double restart_axis_sigma = 0.005;    // of the tube axis' direction [rad] (the scan's axis fit)
  double restart_velocity_sigma = 0.5;  // [m/s] per second lost (at least one)
  double restart_max_accel = 1.5;       // | |mean specific force| - g | at most [m/s^2]

  bool IsValid(std::string* why) const;
  template <class V>
  void Visit(V& v) {
    v("keyframes", keyframes, "window length [keyframes]");
    v("max_span", max_span, "window length limit [s], 0 = none");
    v("max_iterations", max_iterations, "Ceres iterations per solve round");
    v("carry_trust_region", carry_trust_region,
      "start each solve's trust region where the previous one ended (capped)");
    v("max_initial_trust_region", max_initial_trust_region,
      "cap on the carried initial trust region radius");
    v("trust_region_strategy", trust_region_strategy, "levenberg_marquardt or dogleg");
    v("max_trust_region", max_trust_region,
      "Ceres' max_trust_region_radius, also caps the initial radius (0: Ceres' default)");
    v("max_solve_time", max_solve_time, "Ceres time limit per solve round [s]");
    v("rounds", rounds, "solve rounds per scan (points re-associated between rounds)");
    v("max_points_per_scan", max_points_per_scan, "cylinder residuals per keyframe");
    v("reassociate_tolerance", reassociate_tolerance,
      "older keyframes keep their point associations while nothing moved more [m] (0: never)");
    v("fit_chord", fit_chord, "knot spacing of the per-scan fits [m] (0: map.chord)");
    v("init_velocity_sigma", init_velocity_sigma, "first keyframe velocity prior [m/s]");
    v("init_acc_bias_sigma", init_acc_bias_sigma, "first keyframe accelerometer bias prior");
    v("init_gyro_bias_sigma", init_gyro_bias_sigma,
      "first keyframe gyro bias prior [rad/s] (0: from the static initialisation's still "
      "interval)");
    v("knot_prior_sigma", knot_prior_sigma, "new knot's prior along its tangent (slide) [m]");
    v("zupt_window", zupt_window, "zero velocity: IMU still over this long before a keyframe [s]");
    v("zupt_sigma", zupt_sigma, "zero velocity: sigma per component [m/s]");
    v("zupt_max_speed", zupt_max_speed, "zero velocity: not above this predicted speed [m/s]");
    v("zupt_max_accel", zupt_max_accel,
      "zero velocity: mean specific force within this of gravity + bias [m/s^2] (0: untested)");
    v("zupt_max_rate", zupt_max_rate,
      "zero velocity: not above this mean rotation rate (gyro - bias) [rad/s] (0: untested)");
    v("min_knot_inlier_fraction", min_knot_inlier_fraction,
      "skip scans whose knots' median radial inlier fraction is below this (not circular)");
    v("observability_every", observability_every,
      "newest pose's marginal information every n-th keyframe (0: off; costs a Jacobian)");
    v("restart", restart,
      "re-localise on the map after an IMU dropout longer than imu.bridge_max_gap (false: end)");
    v("restart_after_loss", restart_after_loss,
      "also when the estimate left the tunnel (from the keyframe 2 s before)");
    v("max_blind_keyframes", max_blind_keyframes,
      "give the estimate up after this many keyframes in a row without a map point (0: never)");
    v("max_restarts", max_restarts, "restarts per run; the next one ends the odometry");
    v("restart_axial_sigma", restart_axial_sigma,
      "restart: arc-length prior [m] (+ restart_velocity_sigma x the time lost)");
    v("restart_cross_sigma", restart_cross_sigma, "restart: cross-section position prior [m]");
    v("restart_roll_sigma", restart_roll_sigma,
      "restart: attitude prior about the tube axis [rad]");
    v("restart_axis_sigma", restart_axis_sigma,
      "restart: attitude prior across the tube axis (its direction) [rad]");
    v("restart_velocity_sigma", restart_velocity_sigma,
      "restart: velocity prior [m/s] per second lost (at least one)");
    v("restart_max_accel", restart_max_accel,
      "restart: the sweep's mean specific force within this of g [m/s^2]");
  }
};

struct BatchConfig {
  int rounds = 3;           // solve + re-associate rounds
  int max_iterations = 30;  // per round
  // (The batch solves with each keyframe's points as the window selected them:
  // window.max_points_per_scan.)
  int covariance_every = 10;  // pose covariances of every n-th keyframe (0: none)
  // Knot slide prior of the batch (at each knot's first placement) [m]. The window's 0.25 m
  // only conditions its few-iteration solves; in the batch a tight one is an axial
  // measurement nothing made (the placements came from drifting poses).
  double knot_prior_sigma = 10;
  // Cylinder loss scale [sigma] of the first round (of several): wide, so that passes the
  // window left apart are pulled together rather than one rejected.
  double first_loss_scale = 30;

  bool IsValid(std::string* why) const;
  template <class V>
  void Visit(V& v) {
    v("rounds", rounds, "solve + re-association rounds");
    v("max_iterations", max_iterations, "Ceres iterations per round");
    v("covariance_every", covariance_every, "pose covariance of every n-th keyframe (0 none)");
    v("knot_prior_sigma", knot_prior_sigma, "knot slide prior at its first placement [m]");
    v("first_loss_scale", first_loss_scale, "cylinder loss scale of the first round [sigma]");
  }
};

// AprilTags in the tunnel estimator (issue 7): detections of static tags (unknown poses,
// landmarks in the world frame) as KeyframeTagFactors on the keyframe at or before the image
// (the IMU bridges the gap; no state per image). A tag is initialised from its first view
// that passes the gates (single-view pose, tag_view_pose.h); the window keeps a tag as a
// variable while a window keyframe sees it, then freezes it (its close detections go into the
// marginalisation prior with their keyframes: marginalise_min_keyframes, _area_px).
struct EstimatorTagsConfig {
  double size = 0.165;       // black-square edge of every tag [m]
  double pixel_noise = 1.0;  // corner sigma [px]
  double min_area_px = 50;   // smaller detections are not used [px^2]
  // Initialisation gates (TagSLAM's; 0 = off): the first view must be at least this
  // oblique-free and unambiguous.
  double init_min_viewing_angle_deg = 20;
  double init_ambiguity_angle_deg = 60;
  double init_max_ambiguity_ratio = 0.3;
  // A detection whose corners are off by more than this (RMS) at the current estimate is
  // left out of that solve: an outlier, or a view the state cannot explain (0 = no gate).
  double max_error_px = 20;
  // The oldest keyframe's detections of a tag go into the marginalisation prior only once
  // that many keyframes have seen the tag; otherwise they are dropped with the keyframe
  // (0 = always marginalise, -1 = never). With the carried trust region (window) marginalised
  // detections make the window with tags in view 2.1 cm RMS / 4.0 cm max (means over 6 seeds
  // of EstimatorTags.DISABLED_SeedSweep) against 3.8 / 6.5 cm with the restarted radius and
  // dropped detections (the defaults until 2026-12-20), and the 60 s rendered flight's batch
  // 0.6 cm in view (7.7 before). Under the restarted radius they had made the 60 s flight
  // diverge (axial RMS 1.7 m, before the end walls).
  int marginalise_min_keyframes = 0;
  // ... and only detections at least this large (close views; distant ones determine a tag's
  // pose poorly). Marginalising those >= 400 px^2 kept the 60 s flight from diverging (axial
  // RMS 38 cm) but was still worse there than not marginalising (23 cm).
  double marginalise_min_area_px = 400;
  // A frozen (marginalised) tag seen again: "constant" = a fixed landmark the window closes
  // the loop on (its drift since must be within max_error_px), or "fresh" = re-initialised
  // from that view (gates as for a first view) and a variable again, without its old
  // information (like a revisited knot: the window is odometry, the batch closes the loop).
  // "constant" since 2026-12-25 (with window.max_iterations 7): the 60 s rendered flight's
  // window 7.0 / 13.8 -> 3.6 / 7.3 cm RMS / max in view, batch 1.6 / 2.5 -> 0.6 / 0.8 cm;
  // six seeds of the tags test's flight equal (window 1.7 cm mean RMS both; docs/TAGS.md).
  std::string revisit = "constant";
  // With a surveyed tag map (Estimator::SetTagMap): register it once this many of its tags,
  // at least map_min_spread apart (the yaw of the fit), have been seen from this many
  // keyframe views in all.
  int map_min_tags = 3;
  int map_min_views = 10;
  double map_min_spread = 3.0;  // [m]
  // Detections of registered map tags go into the marginalisation prior (the tags are fixed:
  // nothing is linearised but the keyframe), whatever marginalise_min_keyframes says. On the
  // 60 s flight: window axial error in view 0.4 / 3.8 cm instead of 1.8 / 11.9 cm (RMS / max).
  bool map_marginalise = true;

  bool IsValid(std::string* why) const;
  template <class V>
  void Visit(V& v) {
    v("size", size, "black-square edge of every tag [m]");
    v("pixel_noise", pixel_noise, "corner sigma [px]");
    v("min_area_px", min_area_px, "detections smaller than this are not used [px^2]");
    v("init_min_viewing_angle_deg", init_min_viewing_angle_deg,
      "a tag's first view: at least this viewing angle (90 = head-on; 0 = off) [deg]");
    v("init_ambiguity_angle_deg", init_ambiguity_angle_deg,
      "a tag's first view: ambiguity gate below this viewing angle [deg]");
    v("init_max_ambiguity_ratio", init_max_ambiguity_ratio,
      "a tag's first view: largest error ratio best/flipped pose");
    v("max_error_px", max_error_px,
      "detections off by more than this at the current estimate are left out [px]");
    v("marginalise_min_keyframes", marginalise_min_keyframes,
      "marginalise a tag's detections once this many keyframes saw it (-1 never, 0 always)");
    v("marginalise_min_area_px", marginalise_min_area_px,
      "marginalise only detections at least this large [px^2]");
    v("revisit", revisit, "frozen tag seen again: fresh (re-initialised) | constant");
    v("map_min_tags", map_min_tags, "tag map: register once this many of its tags were seen");
    v("map_min_views", map_min_views, "tag map: ... from this many keyframe views in all");
    v("map_min_spread", map_min_spread, "tag map: ... the farthest two at least this apart [m]");
    v("map_marginalise", map_marginalise,
      "tag map: marginalise the detections of its (fixed) tags into the window's prior");
  }
};

// The estimator's map: knots every 1 m (the map library's default is 0.5 m). Each scan's
// knot fits: +-0.5 m slabs (slab is in chords) and the prediction prior (sigma 1 deg on the
// tangent and chord direction, 1 cm on the radius). Against 0.5 m knots without the prior,
// 24 seeds of the 60 s flight (bench/estimator_seeds.sh): arc length +1.1 +- 3.5 cm, NEES
// 45 -> 30, own-map z 0.41 -> 0.37 cm, inclination max 0.99 -> 0.65 deg; per-scan latency
// p50 18.0 -> 12.0 ms, p99 29.0 -> 17.1 ms (bench/estimator_bench.sh); docs/ESTIMATOR.md.
inline MapConfig EstimatorMapDefaults() {
  MapConfig m;
  m.chord = 1.0;
  return m;
}
inline KnotFitConfig EstimatorKnotFitDefaults() {
  KnotFitConfig k;
  k.slab = 0.5;
  k.prediction_sigma_deg = 1;
  k.prediction_sigma_radius = 0.01;
  return k;
}

struct EstimatorConfig {
  MapConfig map = EstimatorMapDefaults();
  ImuPreintegrationConfig imu;
  StaticInitConfig static_init;
  LidarPreprocessConfig lidar;
  KnotFitConfig knots = EstimatorKnotFitDefaults();  // chord taken from map.chord
  EndWallConfig walls;  // end walls (gates) as axial measurements (factors.wall)
  FactorsConfig factors;
  MapBuilderConfig map_builder;
  WindowConfig window;
  BatchConfig batch;
  KnotChainSigmas chain;
  EstimatorTagsConfig tags;
  TagDetectorConfig tag_detector;
};

// Information of the newest pose (marginal over the window), in the tunnel frame A(s) of the
// map at the pose: 1/sigma^2 along the axis, across (y, z) and about the axis (roll).
struct Observability {
  int64_t t_ns = 0;
  double s = 0;
  double info_axial = 0, info_lateral = 0, info_vertical = 0, info_roll = 0;
  double sigma_axial = 0, sigma_lateral = 0, sigma_vertical = 0, sigma_roll = 0;  // [m], [rad]
};

struct ScanReport {
  int64_t t_ns = 0;
  bool keyframe = false;
  bool still = false;         // zero-velocity update at this keyframe
  std::string skipped;        // why the scan was not used, if so
  bool not_circular = false;  // skipped: its tunnel is not circular (min_knot_inlier_fraction)
  int knots_fitted = 0, knots_added = 0, map_knots = 0;
  ScanAssociationStats association;
  int iterations = 0;
  double frontend_ms = 0, solve_ms = 0, marginalize_ms = 0, total_ms = 0;
  double associate_ms = 0, ceres_ms = 0, observability_ms = 0;  // parts of solve_ms
  int tag_observations = 0, tags_added = 0;  // detections attached to this keyframe, new tags
  int tags_gated = 0;   // window detections left out of the last solve (max_error_px)
  int wall_points = 0;  // end-wall inliers of this keyframe, in its WallPlaneFactors (0: none)
  int wall_id = -1;     // the (first) wall it measured, -1 none
  // The body's distance to that wall (n . p - d) right after this scan's solve: what the robot
  // knew then (the final estimate moves the wall, not the marginalised poses) [m]; NaN none.
  double wall_distance = std::numeric_limits<double>::quiet_NaN();
  // The tube this scan sees (its fitted root knot's centre, a measurement of the scan alone)
  // from the map's spine, with the pose as solved [m]; NaN none. Centimetres while lidar and
  // estimate agree.
  double fit_offset = std::numeric_limits<double>::quiet_NaN();
  std::optional<Observability> observability;
};

// A keyframe's estimate: the latest (for keyframes still in the window) or final one.
struct KeyframeEstimate {
  int64_t t_ns = 0;
  Pose T_W_B;
  Eigen::Vector3d v_W = Eigen::Vector3d::Zero();
  ImuBias bias;
  Pose T_W_B_realtime;       // the estimate right after its own scan's solve
  int tag_observations = 0;  // tag detections attached to this keyframe
  std::optional<Eigen::Matrix<double, 6, 6>> covariance;  // pose tangent [dphi, drho] (batch)
  // Window: (s, y, z, roll, pitch, yaw) in the map as it was when the keyframe left the window
  // (A(s), G(s)); what the robot knew. Revisits re-estimate knots, so a marginalised pose
  // need not fit the final map. Unset for keyframes still in the window and after the batch.
  std::optional<Eigen::Matrix<double, 6, 1>> local;
};

struct BatchReport {
  int keyframes = 0, knots = 0, residuals = 0, iterations = 0;
  double cost_initial = 0, cost_final = 0, wall_s = 0, covariance_s = 0;
  std::string termination;
};

class Estimator {
 public:
  Estimator(const EstimatorConfig& config, const ImuCalibration& imu,
            const LidarCalibration& lidar);
  ~Estimator();

  // IMU samples in time order (an out-of-order or duplicate sample is an error, not used).
  // Each sample is held back until the next one arrives, which tells whether it was a
  // single-sample spike (imu.spike_gyro / spike_accel; dropped with a warning).
  Status AddImu(const ImuSample& s);
  // A scan (stamp = sweep start); processed once the IMU covers its sweep. Out-of-order
  // scans are an error; empty or tunnel-less scans are logged skips (see TakeReports).
  Status AddLidarScan(const LidarScan& scan);
  // The cameras (with T_cam_imu) whose images or detections follow; before the first image.
  Status SetCameras(const std::vector<CameraCalibration>& cameras);
  // Tag detections of camera `cam`'s image at t_ns (camera clock; libapriltag's corner
  // convention, pixel centres at +0.5), in time order per camera. Used with the keyframe at
  // or before the image once that keyframe's scan is processed (images before the first
  // keyframe are dropped). Unknown camera, non-finite corners or out-of-order stamps: errors.
  Status AddTagDetections(int cam, int64_t t_ns, const std::vector<TagDetection>& detections);
  // Detects tags in an image (config tag_detector) and adds them; `detections` (optional)
  // receives how many were found.
  Status AddImage(int cam, int64_t t_ns, const GrayImage& image, int* detections = nullptr);
  // Uses the held IMU sample and processes the scans still waiting for IMU (call at the end
  // of a stream).
  void Flush();
  int imu_spikes() const { return imu_spikes_; }  // IMU samples dropped as spikes so far
  // Reports of the scans processed since the last call.
  std::vector<ScanReport> TakeReports();

  bool initialised() const { return initialised_; }
  // Why the estimate was given up (the newest pose left the tunnel or its map, or a dropout
  // came after window.max_restarts restarts), empty while it holds. Every later scan is then
  // a logged skip with this reason; what came before is kept.
  const std::string& lost() const { return lost_; }
  // The restarts so far (window.restart): when the estimate was given up and why, and the
  // re-localised keyframe's time (0 while still waiting for a scan to re-localise on).
  struct Restart {
    int64_t lost_t_ns = 0, relocalised_t_ns = 0;
    std::string reason;
  };
  const std::vector<Restart>& restarts() const { return restarts_; }
  // The newest keyframe's state (nullopt before initialisation).
  std::optional<KeyframeEstimate> LatestState() const;
  // The world map: frozen knots and the window's current ones.
  const KnotChain& map() const { return map_; }
  // Every keyframe so far, in time order (marginalised ones with their final window values).
  std::vector<KeyframeEstimate> Keyframes() const;
  const std::vector<Observability>& observability() const { return observability_; }
  // A surveyed tag map (T_M_tag by id, M gravity-aligned, e.g. an earlier run's tags.yaml or
  // a TagSLAM map): localisation against it, as the thesis's second TagSLAM run. Its tags
  // are estimated as unknown ones until map_min_tags of them were seen from map_min_views
  // keyframe views; then the map is registered to the world (T_W_M, 4-DoF fit of the
  // tags' corners as estimated then) and every map tag is held at T_W_M T_M_tag, constant,
  // in the window and the batch, so that each later view fixes the robot to the map.
  // Call before the first scan; tags not in the map stay landmarks.
  Status SetTagMap(std::map<int, Pose> T_M_tag);
  // T_W_M once the map is registered.
  std::optional<Pose> TagMapRegistration() const { return T_W_M_; }
  // The newest keyframe's time when the map was registered (0 before).
  int64_t TagMapRegistrationTime() const { return map_registered_t_ns_; }
  // End walls (gates) seen so far: the planes n . x = d in W at their current values.
  struct Wall {
    int id = 0;
    Eigen::Vector3d n = Eigen::Vector3d::UnitX();
    double d = 0;
    int keyframes = 0;  // keyframes that saw it
  };
  std::vector<Wall> Walls() const;
  // The tag landmarks (T_W_tag in TagSLAM's tag frame) at their current values; after
  // SolveBatch with batch.covariance_every > 0 with their sigmas (tag-frame tangent, as
  // TagSLAM writes them).
  std::vector<TagPose> Tags() const;
  // The last SolveBatch's marginal covariances of its variable tags, tangent [dphi, drho] of
  // PoseManifold (drho in the tag frame: world-frame position covariance R S_rho R^T).
  std::map<int, Eigen::Matrix<double, 6, 6>> TagCovariances() const;
  // Per tag id: how many keyframes saw it (a tag seen by one keyframe is mapped from that
  // view alone and constrains nothing else).
  std::map<int, int> TagKeyframeCounts() const;

  // Full batch over every keyframe and knot, initialised from the current estimates;
  // afterwards Keyframes() and map() hold the batch solution.
  Status SolveBatch(BatchReport* report);

 private:
  struct Keyframe;
  void ProcessPending();
  void UseImu(const ImuSample& s);  // into the buffer, then the scans it completes
  // ImuPreintegrationConfig::spike_gyro / spike_accel: h between its neighbours is a spike.
  bool IsImuSpike(const ImuSample& prev, const ImuSample& h, const ImuSample& next) const;
  bool KeepAssociation(const Keyframe& kf, int front, int back) const;
  Status ProcessScan(const LidarScan& scan, ScanReport* rep);
  Status Initialise(int64_t t_ns);
  Status Predict(const Keyframe& from, int64_t t_ns, NavState* out, ImuPreintegration* pim) const;
  void SolveWindow(ScanReport* rep);
  void Marginalise();
  void AssociateWindow(const KnotChain& chain, int id_offset, ScanAssociationStats* stats);
  // The map takes the store's knots (except frozen ones); returns how many moves were kept
  // back because they do not make a consistent chain (`why`: the first such pair).
  int SyncMapFromStore(std::string* why = nullptr);
  std::set<int> PriorKnotIds() const;
  // Whether the mean specific force over [t0, t1] is gravity at T_W_B's attitude plus the
  // accelerometer bias within window.zupt_max_accel (true when that is 0).
  bool SpecificForceIsGravity(int64_t t0_ns, int64_t t1_ns, const Pose& T_W_B,
                              const ImuBias& bias) const;
  // The first keyframe's gauge, velocity and bias priors (window, marginaliser, batch).
  int AddInitialPriors(FactorSink* sink,
                       KeyframeState* first) const;  // store ids of the knots in the prior
  // A restarted keyframe's pose, velocity and bias priors (window, marginaliser, batch).
  int AddRestartPriors(FactorSink* sink, Keyframe* kf) const;
  // Gives the estimate up at t (reason); the next scans re-localise (Relocalise) from the
  // newest keyframe, joining the window (a dropout), or when the window's states are suspect
  // (a loss) from the newest marginalised one 2 s before, the window's keyframes to the
  // history and its prior, knots and tags out. False when max_restarts is reached (then
  // lost_ is set).
  bool BeginRestart(int64_t t_ns, const std::string& reason, bool window_suspect);
  // The restart keyframe's state from the scan's fit at [t, t_end] and its priors' sqrt
  // information (pose; velocity sigma in *sigma_v).
  Status Relocalise(const KnotFitResult& fit, int64_t t_ns, int64_t t_end_ns, NavState* x,
                    Matrix6d* S_pose, double* sigma_v) const;
  void ComputeObservability(ceres::Problem* problem, ScanReport* rep);
  void AddKnotsFromMap();  // the map's knots the store does not hold yet
  void Reactivate(int id);
  struct TagObservation;
  void AttachTagFrames(int64_t t_end, ScanReport* rep);
  Pose CameraInBody(const Keyframe& kf, const TagObservation& obs) const;
  // The keyframe's tag factors (those whose tag `use` accepts, if given); returns how many.
  int AddTagFactors(FactorSink* sink, Keyframe* kf,
                    const std::function<bool(const TagObservation&)>& use = {});
  std::set<int> PriorTagIds() const;
  std::set<int> PriorWallIds() const;
  // End walls in the scan (factors.wall) attached to the keyframe: matched to known walls or
  // new ones; returns the residual count.
  int AttachWalls(const ProcessedScan& scan, const KnotFitResult& fit, const Pose& T_W_L,
                  Keyframe* kf);
  int AddWallFactors(FactorSink* sink, Keyframe* kf);

  static KeyframeEstimate EstimateOf(const Keyframe& kf);

  EstimatorConfig config_;
  ImuCalibration imu_calib_;
  LidarCalibration lidar_calib_;
  ImuNoise noise_;
  Pose T_B_L_;
  std::unique_ptr<FactorBuilder> builder_;

  std::vector<ImuSample> imu_;
  std::optional<ImuSample> imu_held_;  // the newest sample, until its successor judges it
  int imu_spikes_ = 0;
  std::deque<LidarScan> pending_;
  int64_t last_scan_t_ = -1;
  int64_t processed_scan_t_ = -1;  // the newest scan taken from pending_
  std::vector<ScanReport> reports_;

  bool initialised_ = false;
  std::string lost_;  // see lost()
  std::vector<Restart> restarts_;
  // While a restart waits for its re-localisation: the last keyframe before it (time, state).
  struct LastGood {
    int64_t t_ns = 0;
    NavState x;
    ImuBias bias;
  };
  std::optional<LastGood> restart_from_;
  // Between a restart's start and its re-localisation.
  bool Restarting() const { return !restarts_.empty() && restarts_.back().relocalised_t_ns == 0; }
  int blind_keyframes_ = 0;    // in a row, see WindowConfig::max_blind_keyframes
  bool restart_link_ = false;  // the restart joins the window (a dropout) or starts anew
  StateStore store_;
  std::deque<std::unique_ptr<Keyframe>> window_;
  std::vector<std::unique_ptr<Keyframe>> history_;  // marginalised keyframes
  KnotChain map_;
  std::set<int> frozen_;            // marginalised knots (constants)
  std::set<int> absorbed_pairs_;    // chain factors (a, a + 1) already in a prior, by a
  std::set<int> absorbed_triples_;  // bend-change factors (a .. a + 2) already in a prior
  // A knot's slide prior not absorbed yet: its value at placement (KnotSlidePrior at its r).
  std::map<int, Knot> knot_priors_;
  Pose T0_;                                       // the first keyframe's priors: gauge mean,
  Eigen::Vector3d v0_ = Eigen::Vector3d::Zero();  // velocity and
  ImuBias b0_;                                    // bias means
  // The still interval before the first keyframe (factors.rest_gravity): its mean specific
  // force, the rotation from its end to the first keyframe and the sigma per axis (0: none).
  Eigen::Vector3d rest_f_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d rest_dR_ = Eigen::Matrix3d::Identity();
  double rest_sigma_ = 0;
  double rest_gyro_sigma_ = 2e-3;     // the first keyframe's gyro bias prior [rad/s]
  std::map<int, Knot> knot_initial_;  // every knot's initial value (the batch's knot priors)
  std::map<int, Eigen::Matrix<double, 6, 6>> tag_covariance_;  // the last batch's
  std::unique_ptr<MarginalizationPriorFactor> prior_;
  double trust_region_ = 0;  // the last window solve's final trust region radius (0: none)
  std::vector<double*> prior_blocks_;
  std::vector<Observability> observability_;
  int64_t solves_ = 0;
  // Tags: cameras, detector, detections waiting for their keyframe (by IMU time), frozen tags.
  std::vector<CameraCalibration> cameras_;
  std::vector<Pose> T_B_C_;
  std::vector<int64_t> last_image_t_;
  std::unique_ptr<TagDetector> detector_;
  struct TagFrame {
    int cam = 0;
    int64_t t_ns = 0;  // IMU clock
    std::vector<TagDetection> detections;
  };
  std::deque<TagFrame> tag_frames_;
  std::set<int> frozen_tags_;
  // The surveyed tag map, its registration, and the keyframe views of its tags before that.
  std::map<int, Pose> tag_map_;
  std::optional<Pose> T_W_M_;
  int map_views_ = 0;
  int64_t map_registered_t_ns_ = 0;
  void MaybeRegisterTagMap();
  bool MapTag(int id) const { return T_W_M_ && tag_map_.count(id) > 0; }
  // Keyframes that saw each tag since its (re-)initialisation (marginalise_min_keyframes;
  // TagKeyframeCounts() counts all keyframes instead).
  std::map<int, int> tag_keyframes_;
};

}  // namespace tunnelsam

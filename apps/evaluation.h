// Trajectory and map evaluation against ground truth (issue 6's `tunnelsam evaluate`):
// ATE after SE(3) and 4-DoF (yaw + translation) alignment, RPE over travelled distance,
// axial drift in % of distance, cross-section (y, z) errors in the true tunnel frame A(s),
// roll/pitch/yaw errors in G(s), map errors (radius, spine distance, inclination) and
// latency percentiles. Pure computation; the command writes files and plots.
#pragma once

#include <cmath>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/geometry/se3.h"
#include "core/io/csv.h"
#include "core/map/knot_chain.h"

namespace tunnelsam::app {

enum class Alignment { kNone, kFirstPose, kFourDof, kSe3 };
Status ParseAlignment(const std::string& name, Alignment* out);

struct Quantiles {
  double rmse = 0, median = 0, p95 = 0, max = 0;
  size_t n = 0;
};
Quantiles Summarise(const std::vector<double>& v);  // of |v| for median/p95/max

// Per estimated pose (ground truth interpolated at its time; poses outside the truth's
// span are unmatched).
struct PoseError {
  double t = 0;
  double s_true = 0;                    // arc length of the true position along the true spine [m]
  double distance = 0;                  // travelled (true) distance since the first pose [m]
  double axial = 0;                     // s_est - s_true [m]
  double y = 0, z = 0;                  // cross-section error in A(s_true) [m]
  double roll = 0, pitch = 0, yaw = 0;  // in G(s_true) [rad]
  double position = 0;                  // |p_est - p_true| after the tunnel-metric alignment [m]
};

// The estimate against its own map (intrinsic, alignment-free): what the robot knows about
// where it is in the tunnel. Cross-section and attitude in the estimated map's A(s)/G(s)
// against the truth's in the true map's; the axial error as the arc length travelled since
// the first pose; its consistency with the reported sigma_axial (NEES).
struct IntrinsicEvaluation {
  bool valid = false;
  bool reversed = false;  // the estimated map's s runs against the truth's (flipped for this)
  Quantiles y, z, roll_deg, pitch_deg, yaw_deg, axial;
  size_t with_sigma = 0;     // poses with a finite reported sigma_axial
  double axial_nees = 0;     // mean (axial error / sigma_axial)^2 over them (1 if consistent)
  double within_3sigma = 0;  // fraction with |axial error| <= 3 sigma_axial
  std::vector<double> t, axial_errors, y_errors, z_errors;    // per matched pose [s], [m]
  std::vector<double> roll_errors, pitch_errors, yaw_errors;  // [deg]
};

struct RpeStat {
  double segment = 0;  // [m]
  Quantiles translation, rotation_deg;
};

struct TrajectoryEvaluation {
  size_t matched = 0, unmatched = 0;
  double distance = 0;          // true path length over the matched poses [m]
  Quantiles ate_se3, ate_4dof;  // position errors after each alignment [m]
  std::vector<RpeStat> rpe;
  Quantiles axial, y, z, roll_deg, pitch_deg, yaw_deg;
  double axial_drift_pct = 0;      // |axial error at the end| / distance * 100
  double max_axial_drift_pct = 0;  // max over poses beyond 5 m of |axial| / distance
  std::vector<PoseError> errors;
  Pose alignment;  // applied to the estimate for the tunnel metrics
};

struct MapEvaluation {
  size_t knots = 0, outside = 0;  // outside: beyond the true map's ends
  Quantiles radius_pct, spine_distance, inclination_deg;
  // The map's inclination profile against the truth's after the one shift along the true
  // spine that fits it best (within +-kMaxProfileShift): the shape of a bend apart from where
  // the (axially drifting) trajectory placed it. profile_shift_m = d: each knot is compared
  // with the truth at its true arc length + d. A map that is right but has its 12 m radius
  // bend 0.6 m further along than the truth is 2.9 deg off in inclination_deg and ~0 here,
  // with d = -0.6.
  Quantiles inclination_shape_deg;
  double profile_shift_m = 0;
  static constexpr double kMaxProfileShift = 2.0;  // [m]
  // Shifts whose RMSE is within this of the best fit alike; the smallest of them is taken.
  static constexpr double kShapeTolerance = 0.01;  // [deg]
  struct KnotError {
    double s = 0;  // the knot's arc length in the estimated map [m]
    double s_true = 0, radius_pct = 0, distance = 0, inclination_deg = 0;
  };
  std::vector<KnotError> per_knot;  // the knots within the true map's span, in map order
};

struct EvaluationConfig {
  Alignment tunnel_alignment = Alignment::kFourDof;  // for the tunnel-frame metrics
  std::vector<double> rpe_segments{1, 5, 10};        // [m]
};

// Best rigid alignments: AlignSe3, AlignFourDof (core/geometry/se3.h).

Status EvaluateTrajectory(const std::vector<StampedPose>& estimate,
                          const std::vector<GroundTruthState>& truth, const KnotChain& map,
                          const EvaluationConfig& config, TrajectoryEvaluation* out);

// Knots of an estimated map (already in the truth's frame via `alignment`).
// An estimator's own tunnel-frame estimate of one pose (trajectory_local.csv).
struct LocalEstimate {
  int64_t t_ns = 0;
  double s = 0, y = 0, z = 0, roll = 0, pitch = 0, yaw = 0;  // [m], [rad] in A(s) / G(s)
  double sigma_axial = NAN;                                  // reported, NaN if none
};

// Local estimates from poses projected onto an estimated map (when an output has no
// trajectory_local.csv).
std::vector<LocalEstimate> ProjectOntoMap(const std::vector<StampedPose>& estimate,
                                          const KnotChain& estimated_map);

Status EvaluateIntrinsic(const std::vector<LocalEstimate>& estimate,
                         const std::vector<GroundTruthState>& truth, const KnotChain& true_map,
                         IntrinsicEvaluation* out);

// The world position's axial error, the quantity a window's reported sigma_axial describes
// (the marginal of the newest pose's position along A(s), in a world whose gauge is the first
// keyframe): the estimate placed on the truth by its first matched pose (translation and yaw;
// roll and pitch are gravity's in both), each position's error along the true spine's tangent
// at the true position. The own-map arc length (IntrinsicEvaluation::axial) also moves with
// the map's own parametrisation (a knot sliding along a straight tube shifts every later s),
// which no pose sigma covers.
struct AxialConsistency {
  Quantiles error;        // over every matched pose [m]
  size_t with_sigma = 0;  // poses with a finite reported sigma_axial
  double nees = 0;        // mean (error / sigma_axial)^2 over them (1 if consistent)
  double within_3sigma = 0;
  std::vector<double> t, errors, sigmas;  // per matched pose [s], [m], [m] (NaN: none)
};

Status EvaluateAxialConsistency(const std::vector<StampedPose>& estimate,
                                const std::vector<LocalEstimate>& local,
                                const std::vector<GroundTruthState>& truth,
                                const KnotChain& true_map, AxialConsistency* out);

// `s`: the knots' arc lengths in their map (per_knot's s; may be empty).
MapEvaluation EvaluateMap(const std::vector<Knot>& knots, const std::vector<double>& s,
                          const Pose& alignment, const KnotChain& truth);

}  // namespace tunnelsam::app

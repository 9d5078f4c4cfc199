// TagSLAM-compatible full-batch tag SLAM (issue 7; ../shared/docs/TAGSLAM.md): from TagSLAM's
// inputs (tagslam.yaml, cameras.yaml, camera_poses.yaml, a detection bag) to the poses of
// every body, tag and camera, with TagSLAM's factor families and measurement gates.
//
// How it runs: frames (one per header stamp) are taken in time order. A frame's detections
// are filtered (tag id remaps, squash, ignored/unknown tags, hamming) and gated (viewing
// angle, area, pose ambiguity; frontends/tags/tag_view_pose). Values are then established as
// TagSLAM does: a detection whose chain rig-camera-tag-body has one unknown pose sets it from
// the tag's single-view pose (IPPE), repeatedly; dynamic bodies with (fake) odometry fall
// back on their previous pose. The frame's new values are refined with the already known
// ones held fixed, and a frame whose corner error (GTSAM's 0.5 r^2) exceeds
// max_subgraph_error is dropped (TagSLAM's subgraph gate). Finally all accepted factors go
// into one Levenberg-Marquardt solve (Ceres' Schur complement: SuiteSparse, or dense where
// the reduced system is small and dense), TagSLAM's published result being a final full
// batch too. Covariances of tags, static bodies and extrinsics follow
// (ComputeMarginalCovariances); a rank-deficient problem is reported by naming the variables
// without enough constraints instead of failing.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "core/camera/camera_model.h"
#include "core/common/status.h"
#include "core/geometry/se3.h"
#include "core/io/tagslam_io.h"

namespace tunnelsam {

struct TagSlamConfig {
  // TagSLAM's gates (thresholds from tagslam_parameters), each switchable.
  bool gate_viewing_angle = true;
  bool gate_area = true;
  bool gate_ambiguity = true;
  bool gate_subgraph = true;
  double ambiguity_angle_deg = 60;  // TagSLAM's fixed values
  double max_ambiguity_ratio = 0.3;
  // Factor families (ablations).
  bool wiggle = true;                // per-frame camera poses where cameras.yaml asks for them
  bool odometry = true;              // relative priors from odometry messages
  bool fake_odometry = true;         // identity relative priors where the body asks for them
  bool odometry_first = true;        // TagSLAM's order: (fake) odometry places a body before views
  bool measurements = true;          // distance, coordinate and plane measurements
  std::string corner_loss = "none";  // none | huber | cauchy (TagSLAM: none)
  double corner_loss_scale = 3;      // in units of pixel_noise
  // Re-optimisation of everything established so far whenever the number of accepted
  // detections has grown by `refine_growth` (from 64 on), iterations each (0: off; 5 until
  // 2026-12-23; 2: test_13 1.51 -> 1.37 s, test_14 3.25 -> 3.08 s, results as before; 0 or 1
  // cost the final batch an iteration on test_21).
  int refine_iterations = 2;
  // 3 would add a re-optimisation at ~5.2 k detections on test_13 (frame ~300 of 681): final
  // batch 7 -> 4 iterations, processing 1.17 -> 1.04 s (10.6x TagSLAM), every reference
  // result as before; but test_20's gate then drops 1159 more detections (subgraph
  // rejections 568 -> 1729) and 194 of its frames, and test_12 takes 0.65 -> 0.71 s. The
  // final batch's iterations are chaotic in this knob (test_13: 2.5 -> 6, 2 -> 7, 2 with
  // refine_until 1 -> 23).
  double refine_growth = 4;
  // ... only while fewer than this fraction of the frames are processed: the final batch
  // redoes a late one (test_14: the last, at frame 3817 of 5178, cost 0.75 s of 7.9 and
  // changed no accepted detection or result).
  double refine_until = 0.5;
  // Per-frame subgraph solves (the gate's error is measured after them): run to
  // convergence (but see subgraph_stop_at_gate) like TagSLAM's GTSAM Levenberg-Marquardt (up to 100
  // iterations, stop at a relative cost change of 1e-5, GTSAM's relativeErrorTol) from
  // near-Gauss-Newton steps. Capped at 10 iterations from Ceres' default radius of 1e4 the frames'
  // weakly held directions (the tags' subgraph priors, 0.1 m / 0.1 rad) crept and most solves hit
  // the cap: test_13 5287 iterations in 1017 solves against 4169 now (0.67 -> 0.49 s), test_14 0.96
  // -> 0.51 s, and test_3 rejected 11 detections at the gate that TagSLAM uses.
  int subgraph_max_iterations = 100;
  double subgraph_function_tolerance = 1e-5;
  double subgraph_initial_trust_region = 1e8;
  // With the gate on, a frame's solve with its known values held by subgraph priors stops at
  // the first iterate whose largest factor error passes the gate (a frame that never passes
  // still runs to convergence, so no frame is rejected that the converged solve would keep).
  // The frame's new values then start the graph less converged; the final batch ends at the
  // same solution. test_13: init 0.86 -> 0.71 s (half its frames need that solve), every
  // reference case's accepted detections and results as before; it can keep a frame the
  // converged solve would drop: test_20 168 more detections (docs/TAGS.md). false: TagSLAM's
  // gate exactly.
  bool subgraph_stop_at_gate = true;
  // Final batch.
  int max_iterations = 100;
  std::string trust_region = "levenberg_marquardt";  // | dogleg
  double function_tolerance = 1e-10;
  // Ceres' non-monotonic trust region (steps may raise the cost for a few iterations): a
  // weak absolute prior (test_14: tag 44's rotation, 0.1 rad) leaves a curved valley
  // along which monotonic LM creeps (37 iterations, 12.2 s); non-monotonic: 15, 5.4 s,
  // the same cost and solution (rig 0.007 cm apart).
  bool nonmonotonic_steps = true;
  // Levenberg-Marquardt's first trust region (1 / lambda). The initialisation is already
  // close (test_14's cost drops 403573 -> 8966 in two steps), so near-Gauss-Newton steps
  // from the start: with Ceres' 1e4 the radius grew x3 per step and test_14 took 15
  // iterations (5.4 s); with 1e8, 7 (2.8 s); failed steps still shrink it.
  double initial_trust_region = 1e8;
  int threads = 1;
  bool covariances = true;

  bool IsValid(std::string* why) const;
  template <class V>
  void Visit(V& v) {
    v("gate_viewing_angle", gate_viewing_angle,
      "drop tags seen at less than minimum_viewing_angle");
    v("gate_area", gate_area, "drop tags smaller than minimum_tag_area [px^2]");
    v("gate_ambiguity", gate_ambiguity, "drop tags whose pose could flip (ratio, below angle)");
    v("gate_subgraph", gate_subgraph, "drop frames whose corner error exceeds max_subgraph_error");
    v("ambiguity_angle_deg", ambiguity_angle_deg, "ambiguity gate applies below this view angle");
    v("max_ambiguity_ratio", max_ambiguity_ratio, "largest accepted flip error ratio");
    v("wiggle", wiggle, "per-frame camera poses (flexible extrinsics) where configured");
    v("odometry", odometry, "relative pose priors from odometry messages");
    v("fake_odometry", fake_odometry, "identity relative priors between frames where configured");
    v("odometry_first", odometry_first,
      "initialise dynamic bodies from (fake) odometry before single views (TagSLAM's order)");
    v("measurements", measurements, "distance, coordinate and plane measurements");
    v("corner_loss", corner_loss, "robust loss on corner factors: none | huber | cauchy");
    v("corner_loss_scale", corner_loss_scale, "robust loss scale [pixel_noise]");
    v("refine_iterations", refine_iterations,
      "iterations of the intermediate re-optimisations (0: off)");
    v("refine_growth", refine_growth,
      "re-optimise each time the accepted detections have grown by this factor (> 1)");
    v("refine_until", refine_until,
      "intermediate re-optimisations only before this fraction of the frames (1: throughout)");
    v("subgraph_max_iterations", subgraph_max_iterations,
      "Levenberg-Marquardt iterations of a frame's subgraph solve");
    v("subgraph_function_tolerance", subgraph_function_tolerance,
      "relative cost change that ends a subgraph solve");
    v("subgraph_stop_at_gate", subgraph_stop_at_gate,
      "a frame's solve with priors stops once its largest factor error passes the gate");
    v("subgraph_initial_trust_region", subgraph_initial_trust_region,
      "subgraph solves: first trust region radius (1 / LM lambda)");
    v("max_iterations", max_iterations, "Levenberg-Marquardt iterations of the final batch");
    v("trust_region", trust_region, "final batch strategy: levenberg_marquardt | dogleg");
    v("function_tolerance", function_tolerance, "relative cost change that ends the batch");
    v("initial_trust_region", initial_trust_region,
      "final batch: first trust region radius (1 / LM lambda)");
    v("nonmonotonic_steps", nonmonotonic_steps,
      "final batch may raise the cost for a few steps (faster along curved valleys)");
    v("threads", threads, "Ceres threads");
    v("covariances", covariances, "marginal covariances of tags, static bodies, extrinsics");
  }
};

struct CornerStats {
  int detections = 0, corners = 0;
  int missing = 0;  // accepted detections whose poses the solution lacks
  double rms_px = 0, median_px = 0, p95_px = 0, max_px = 0;  // per-corner |duv|
};

struct TagSlamReport {
  int frames = 0, detections = 0, accepted = 0;
  std::map<std::string, int> rejected;  // by reason
  int corner_factors = 0, prior_factors = 0, relative_factors = 0, measurement_factors = 0;
  int variables = 0, iterations = 0;
  double initial_cost = 0, final_cost = 0;  // 0.5 r^2 (GTSAM's error)
  double init_s = 0, solve_s = 0, covariance_s = 0;
  bool converged = false;
  std::vector<std::string> unconstrained;  // variables the factors do not pin down
  std::string covariance_status;
  CornerStats corners;
};

// Sigmas (sqrt of the marginal diagonal) [rotation (3), translation (3)].
struct TagSlamSigmas {
  std::map<std::string, Vector6d> static_bodies;
  std::map<int, Vector6d> tags;
  std::map<std::string, Matrix6d> camera_covariances;  // [rotation, translation]
};

class TagSlam {
 public:
  static Status Create(const TagSlamInputs& in, const TagSlamConfig& cfg,
                       std::unique_ptr<TagSlam>* out);
  ~TagSlam();

  // Initialisation and the final batch. Errors only for inconsistent inputs; a problem
  // that cannot be fully solved still leaves its best solution in solution().
  Status Run(TagSlamReport* report);

  const TagSlamSolution& solution() const;
  const TagSlamSigmas& sigmas() const;
  // Corner residuals of the accepted detections at `s`. When `s` lacks per-frame camera
  // poses although wiggle is on, `complete_wiggle` solves each of them with everything else
  // held at `s` (what TagSLAM's reference.bag does not store); otherwise the static
  // extrinsics are used.
  CornerStats EvaluateCorners(const TagSlamSolution& s, bool complete_wiggle) const;
  // The final batch's total cost (Ceres' 0.5 sum of squared whitened residuals: corners,
  // odometry, priors, measurements) with the variables at s, e.g. TagSLAM's solution; the
  // variables s does not have keep this run's values and are counted in *kept. (Whether a
  // solution with lower corner residuals is a better optimum of the whole graph.)
  double TotalCost(const TagSlamSolution& s, int* kept = nullptr);
  // The final batch's solve (same factors, same solver options) started at `start` instead
  // of this run's initialisation, e.g. at TagSLAM's solution: where this graph's optimiser
  // goes from there tells whether `start` is a stationary point of this graph. Variables
  // `start` lacks start at this run's values. This run's own solution is left unchanged.
  Status SolveFrom(const TagSlamSolution& start, TagSlamSolution* out, double* final_cost,
                   int* iterations = nullptr);
  // Accepted corner observations (for tag_corners.txt).
  struct CornerRecord {
    int64_t t_ns;
    int tag_id, camera;
    std::array<Eigen::Vector2d, 4> uv;
  };
  std::vector<CornerRecord> AcceptedDetections() const;

 private:
  struct Impl;
  explicit TagSlam(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace tunnelsam

// Per-scan tunnel-map fitting: a preprocessed scan (points, normals, curvatures) -> an
// ordered chain of knots K = (r, t, rho) in the lidar frame, each with a covariance, plus a
// label per point (wall, obstacle, unmapped). Two fitters:
//
//  * kKnots (thesis §7.4, the default): a root knot with r0 . t0 = 0 (the spine point
//    closest to the sensor), then knots extended forward and backward by the chord l with
//    the S^2 x S^2 parametrisation r_i = r_{i-1} + l r^_i (eq. 7.33-7.34). Each knot
//    minimises C_r + C_t + C_W (eq. 7.26-7.29) over the points of its slab (eq. 7.25) with
//    Ceres on manifolds: radial residuals |(I - t t^T)(p - r)| - rho over each point's range
//    sigma, normal residuals n . t over each normal's sigma, and the Watson tangent prior of
//    the slab's normals; curvature weights (eq. 6.19) and a Cauchy loss on every residual
//    stand in for eq. 7.22's weights and reject people and scaffolding. rho is a
//    parameter (its optimum is the weighted mean radius of eq. 7.30). The extension in one
//    direction stops on any of: few points, Watson concentration above stop_kappa
//    (eq. 7.17: no girdle), low mode likelihood of the tangent, a tangent or radius jump,
//    too few inliers, so that the chain ends at a gate instead of turning 90° (thesis
//    Fig. 7.8).
//  * kSegments (thesis §6.4, algorithms 3-9): independent cylindrical segments of length l,
//    axis from the curvature-weighted normal scatter (eq. 6.17-6.19), normal and radius
//    outlier elimination (eq. 6.24, 6.31), algebraic circle fit (eq. 6.25-6.29), extended
//    by l along the previous axis until a segment has too few points. Kept for comparison.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/map/knot_chain.h"
#include "frontends/lidar/scan_preprocessor.h"

namespace tunnelsam {

struct KnotFitConfig {
  std::string method = "knots";  // "knots" (thesis §7.4) or "segments" (thesis §6.4)
  double chord = 0.5;           // knot spacing l [m]; not a YAML key: callers copy MapConfig::chord
  double slab = 1.0;            // knot point set |t.(p - r)| <= slab * l (eq. 7.25)
  int max_knots_per_side = 16;  // forward and backward extensions at most
  int min_points = 60;          // a knot needs this many points in its slab
  int max_points_per_knot = 150;     // evenly subsampled beyond this (speed)
  double curvature_tau = 0.1;        // point weight exp(-(curvature / tau)^2) (eq. 6.19)
  double normal_sigma_floor = 0.05;  // [rad] added in quadrature to each normal's sigma
  double range_sigma_floor = 0.005;  // [m] added in quadrature to each point's sigma
  double robust_scale = 2.5;         // Cauchy scale of the radial and normal residuals [sigma]
  bool reselect = true;    // re-select an extension's slab around its solution, solve again
  int max_iterations = 6;  // Ceres iterations per solve
  // Extension knots: a prior towards the prediction from the previous knot (its tangent for
  // the tangent and the chord direction, its radius); 0 = off here, the estimator's defaults
  // set 1 deg / 1 cm (EstimatorKnotFitDefaults, docs/ESTIMATOR.md "Defaults since 2026-12-24").
  double prediction_sigma_deg = 0;     // on the tangent and the chord direction [deg]
  double prediction_sigma_radius = 0;  // on the radius [m]
  double watson_gamma = 1.0;           // weight of C_W (eq. 7.29)
  double min_girdle_spread = 0.1;      // C_W only when the normals' middle eigenvalue is this
  double min_scan_spread = 0.02;  // a scan whose normals' middle eigenvalue is below: no tunnel
  // Stop rules of §7.4 (per direction).
  double stop_kappa = -5;        // girdle concentration of the slab's normals about t above this
  double min_mode_ratio = 0.05;  // W_m(t) / W_m(mu) below this
  double max_tangent_jump_deg = 12;  // between consecutive tangents (and the chord)
  double max_radius_jump = 0.15;     // |rho_i / rho_{i-1} - 1| above this
  double min_inlier_fraction = 0.6;  // radial inliers among the slab's points
  // Point labels.
  double outlier_distance = 0.12;  // |radial residual| beyond this (and 3 sigma): obstacle [m]
  bool root_at_sensor = true;      // root knot closest to the sensor; else at the centroid
  // Segments fitter (thesis §6.4): outlier thresholds tau_n (eq. 6.24), tau_rho (eq. 6.31).
  double segment_normal_tau = 0.25;
  double segment_radius_tau = 0.15;
  int segment_iterations = 5;

  bool IsValid(std::string* why) const;
  template <class V>
  void Visit(V& v) {
    v("method", method, "knots (thesis 7.4) or segments (thesis 6.4)");
    v("slab", slab, "knot point set half-width in chords (eq. 7.25)");
    v("max_knots_per_side", max_knots_per_side, "forward/backward extensions at most");
    v("min_points", min_points, "points a knot's slab needs");
    v("max_points_per_knot", max_points_per_knot, "subsample slabs beyond this");
    v("curvature_tau", curvature_tau, "curvature weight scale (eq. 6.19)");
    v("normal_sigma_floor", normal_sigma_floor, "added to each normal's sigma [rad]");
    v("range_sigma_floor", range_sigma_floor, "added to each point's sigma [m]");
    v("robust_scale", robust_scale, "Cauchy scale of radial and normal residuals [sigma]");
    v("reselect", reselect, "re-select an extension knot's slab after solving and re-solve");
    v("max_iterations", max_iterations, "Ceres iterations per solve");
    v("prediction_sigma_deg", prediction_sigma_deg,
      "extension knots: prior sigma of tangent and chord towards the prediction [deg], 0 off");
    v("prediction_sigma_radius", prediction_sigma_radius,
      "extension knots: prior sigma of the radius towards the previous one [m], 0 off");
    v("watson_gamma", watson_gamma, "weight of the Watson tangent prior (eq. 7.29)");
    v("min_scan_spread", min_scan_spread, "no tunnel if the scan's normals spread less");
    v("min_girdle_spread", min_girdle_spread, "C_W only if the normals' middle eigenvalue >= this");
    v("stop_kappa", stop_kappa, "stop when the slab's Watson concentration exceeds this");
    v("min_mode_ratio", min_mode_ratio, "stop when W_m(t)/W_m(mu) falls below this");
    v("max_tangent_jump_deg", max_tangent_jump_deg, "stop on a larger tangent change [deg]");
    v("max_radius_jump", max_radius_jump, "stop on a larger relative radius change");
    v("min_inlier_fraction", min_inlier_fraction, "stop when fewer radial inliers");
    v("outlier_distance", outlier_distance, "radial residual labelling an obstacle [m]");
    v("root_at_sensor", root_at_sensor, "root knot closest to the sensor (else centroid)");
    v("segment_normal_tau", segment_normal_tau, "segments fitter: normal outlier |n.a|");
    v("segment_radius_tau", segment_radius_tau, "segments fitter: radius outlier");
    v("segment_iterations", segment_iterations, "segments fitter: refinement rounds");
  }
};

struct FittedKnot {
  int index = 0;  // 0 for the root, +i forward, -i backward
  Knot knot;      // lidar frame; t points along increasing index
  // Covariance in the knot's tangent space [dr (3), dt (2, s2::TangentBasis(t)), drho];
  // conditional on the previous knot for extensions (as the thesis' eq. 7.38-7.45). Where a
  // knot sits along the spine is a sampling choice (r0 . t0 = 0, one chord from the
  // previous knot), not a measurement: r carries a variance of chord^2 along t. Identity
  // (uninformative) if the knot's Hessian was singular.
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Identity();
  int num_points = 0;  // in its slab
  double inlier_fraction = 0;
  double kappa = 0;  // girdle concentration of the slab's normals about t
  Eigen::Vector3d watson_mode = Eigen::Vector3d::UnitX();
  double mode_ratio = 1;  // W_m(t) / W_m(mu)
  double rms = 0;         // radial RMS of the inliers [m]
};

enum class PointLabel : uint8_t {
  kWall = 0,      // on the fitted surface
  kObstacle = 1,  // within the mapped span but off the surface (people, scaffolding)
  kUnmapped = 2,  // beyond the chain's ends (gate, open ends, nothing fitted)
};

struct KnotFitStats {
  double ms_watson = 0, ms_knots = 0, ms_labels = 0;
  double ms_covariance = 0;  // part of ms_knots
  int solves = 0;
};

struct KnotFitResult {
  std::vector<FittedKnot> knots;            // ordered by index (backward ... root ... forward)
  double chord = 0;                         // the knot spacing fitted (KnotFitConfig::chord)
  std::vector<PointLabel> labels;           // one per input point
  std::string stop_forward, stop_backward;  // why each direction ended
  std::string failure;                      // non-empty when no root knot was found
  Eigen::Vector3d axis = Eigen::Vector3d::UnitX();  // global girdle mode (oriented)
  double axis_kappa = 0;
  KnotFitStats stats;

  int root() const;  // position of index 0 in `knots`, -1 if none
  size_t CountLabel(PointLabel l) const;
};

// Fits the chain. `axis_hint` (lidar frame, may be null) orients the chain (t . hint >= 0);
// without it t0 . x_L >= 0. A scan without a tunnel in it gives no knots and `failure` set
// (not an error); errors are for invalid configs only.
Status FitTunnelKnots(const ProcessedScan& scan, const KnotFitConfig& config,
                      const Eigen::Vector3d* axis_hint, KnotFitResult* out);

// Errors of a fitted knot (world frame) against a ground-truth chain: the closest spine
// point (cross-section centre error), the tangent angle there (lines: sign ignored), the
// relative radius error; beyond_end when the knot projects past the truth's ends (e.g.
// behind a gate).
struct KnotError {
  double centre = 0;       // [m]
  double tangent_deg = 0;  // [deg]
  double radius_rel = 0;   // |rho - rho_true| / rho_true
  double s = 0;            // arc length of the closest truth point [m]
  bool beyond_end = false;
};
KnotError CompareKnot(const Knot& fitted_W, const KnotChain& truth);

}  // namespace tunnelsam

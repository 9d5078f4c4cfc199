// End walls (a gate, bulkhead or closed end across the tube) in a lidar scan: the one
// measurement a straight tube gives of where the robot is along its axis. Candidates are the
// points FitTunnelKnots left beyond an end of the fitted chain (PointLabel::kUnmapped, ahead
// of the end knot, inside its cross-section); a plane whose normal is within max_angle_deg of
// the end knot's tangent is fitted to them by RANSAC (PCL SACSegmentation,
// SACMODEL_PERPENDICULAR_PLANE) and refined by least squares on its inliers.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "core/common/status.h"
#include "frontends/lidar/knot_fitter.h"
#include "frontends/lidar/scan_preprocessor.h"

namespace tunnelsam {

struct EndWallConfig {
  double distance_threshold = 0.08;  // RANSAC inlier distance [m] (~3 range sigmas)
  double max_angle_deg = 20;         // plane normal against the end knot's tangent [deg]
  double inner_fraction = 0.9;       // candidates within this fraction of the end radius of the
                                     // axis (the rim meets the wall: corner returns are neither)
  int min_inliers = 30;              // fewer: no wall
  double min_inlier_fraction = 0.5;  // of the candidates
  int ransac_iterations = 200;
  // The inliers must be a flat wall across the tube, not a person or a pole beyond the
  // chain's end (measured on center-hill: people 0.26-0.72 aligned, one 0.86 at 0.21 m
  // across; the gate 0.97-1.0 within 4.2 m, 0.71 at 4.9 m, >= 0.34 m across):
  double min_aligned = 0.8;  // share of inliers whose own normal is within max_angle_deg
  double min_extent = 0.2;   // 5th-95th percentile extent across the narrower in-plane
                             // direction, fraction of the end radius
  // A wall hides the tube behind it. Clutter at one arc length (a person and a scaffold on
  // opposite walls, seed 8 of center-hill) can pass every check above, but the lidar sees
  // past it: more than max_see_through x inliers scan points more than see_through_margin
  // behind the plane and inside the tube (1.3 end radii of the axis) reject it (measured:
  // clutter 22-275 points behind 34-90 inliers, the gate at most 7 behind 50-220).
  double see_through_margin = 0.3;  // [m]
  double max_see_through = 0.2;     // fraction of the inliers
  // As measurements (solvers/estimator.h: every inlier, in one WallPlaneFactor per scan):
  double flatness = 0.01;       // wall roughness, in quadrature with each point's sigma [m]
  double match_distance = 1.0;  // a detection is a known wall within this offset [m] ...
  double match_angle_deg = 20;  // ... and normal angle [deg]; else a new wall

  bool IsValid(std::string* why) const;
  template <class V>
  void Visit(V& v) {
    v("distance_threshold", distance_threshold, "RANSAC inlier distance [m]");
    v("max_angle_deg", max_angle_deg, "wall normal against the chain end's tangent [deg]");
    v("inner_fraction", inner_fraction, "candidates within this fraction of the end radius");
    v("min_inliers", min_inliers, "minimum inliers of a wall");
    v("min_inlier_fraction", min_inlier_fraction, "minimum inlier share of the candidates");
    v("ransac_iterations", ransac_iterations, "RANSAC iterations");
    v("min_aligned", min_aligned, "share of inliers whose own normal agrees with the wall's");
    v("flatness", flatness, "wall roughness in quadrature with the point sigma [m]");
    v("match_distance", match_distance, "a detection within this offset of a known wall is it [m]");
    v("match_angle_deg", match_angle_deg, "... and within this normal angle [deg]");
    v("min_extent", min_extent, "inliers' narrower in-plane extent, fraction of the end radius");
    v("see_through_margin", see_through_margin, "points this far behind a wall see through it [m]");
    v("max_see_through", max_see_through,
      "no wall if more points than this fraction of its inliers see through it");
  }
};

struct EndWall {
  int end = +1;  // +1: beyond the chain's forward end (last knot), -1: beyond the first
  // The plane n . p = d in the lidar frame; n unit, pointing from the wall into the tube
  // (towards the end knot: n . r_end - d > 0).
  Eigen::Vector3d n = Eigen::Vector3d::UnitX();
  double d = 0;
  std::vector<int> inliers;  // indices into the scan's points
  int candidates = 0;
  double rms = 0;                                      // of the inliers' plane distances [m]
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();  // of the inliers (lidar frame)
};

// Walls beyond either end of `fit`'s chain (none when the chain is empty or nothing flat
// closes it). Errors only for an invalid config.
Status DetectEndWalls(const ProcessedScan& scan, const KnotFitResult& fit,
                      const EndWallConfig& config, std::vector<EndWall>* out);

}  // namespace tunnelsam

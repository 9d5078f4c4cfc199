// The tunnel centreline from the normals of wall-mounted tags (thesis §8.3): tags lie flat
// on the wall, so the line through a tag along its normal (the tag's z axis) crosses the
// tunnel axis. For each tag, its "opposite" is the nearest tag whose normal is at least
// min_pair_angle_deg away (on the other side of the tunnel); the least-squares intersection
// of the two normal lines (eq. 8.1-8.3: p = S^-1 C, S = sum (n n^T - I), C = sum (n n^T - I) p)
// is a centreline point (refined with the normals of the tags within axial_window of it).
// The ordered points are the control points of one 3D Bernstein
// polynomial (a Bezier curve of degree n - 1), as in the thesis; its radius is a degree-2
// Bernstein polynomial in arc length fitted to the tags' distances from the curve. The curve
// is sampled into a KnotChain so that every local-frame tool (A(s), G(s), ToLocal,
// LocalAttitude) applies to it. Gravity must be -z of the frame the tags are given in
// (A(s)/G(s) use it).
#pragma once

#include <Eigen/Core>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "core/common/status.h"
#include "core/geometry/se3.h"
#include "core/map/knot_chain.h"

namespace tunnelsam {

struct TagCentrelineConfig {
  double min_pair_angle_deg = 60;  // normals of an opposite pair differ by at least this
  double max_pair_distance = 10;   // an opposite tag is at most this far [m]
  double max_line_gap = 0.5;       // the two normal lines pass within this of each other [m]
  double min_radius = 0.3;         // the intersection is at least this far from both tags [m]
  double knot_spacing = 0.5;       // sampling of the curve into knots [m]
  // Each point is refined with the normals of every tag within this axial distance of it
  // (the axis direction being the cross product of the pair's normals): a tag's rotation
  // error moves a single pair's point by ~ r * error; n tags average it. 0: pairs only (the
  // thesis).
  double axial_window = 1.0;

  bool IsValid(std::string* why) const;
  template <class V>
  void Visit(V& v) {
    v("min_pair_angle_deg", min_pair_angle_deg,
      "an opposite tag's normal differs by at least this [deg]");
    v("max_pair_distance", max_pair_distance, "an opposite tag is at most this far [m]");
    v("max_line_gap", max_line_gap, "the two normal lines pass within this of each other [m]");
    v("min_radius", min_radius, "the intersection is at least this far from both tags [m]");
    v("knot_spacing", knot_spacing, "knot spacing of the sampled centreline [m]");
    v("axial_window", axial_window,
      "refine each point with all tag normals within this axial distance [m] (0: pairs only)");
  }
};

// Least-squares point closest to the lines {p_i + a n_i} (eq. 8.1-8.3); false when the lines
// are (nearly) parallel. `rms` (optional): RMS distance of the point from the lines.
bool IntersectLines(const std::vector<Eigen::Vector3d>& p, const std::vector<Eigen::Vector3d>& n,
                    Eigen::Vector3d* point, double* rms = nullptr);

// A Bezier curve with the Bernstein basis of degree control.size() - 1 (de Casteljau).
Eigen::Vector3d BernsteinPoint(const std::vector<Eigen::Vector3d>& control, double t);
Eigen::Vector3d BernsteinDerivative(const std::vector<Eigen::Vector3d>& control, double t);

struct TagCentreline {
  std::vector<Eigen::Vector3d> control_points;  // ordered along the tunnel
  std::vector<std::pair<int, int>> pairs;       // tag ids of each control point
  std::vector<double> pair_gap;                 // RMS line distance of each intersection [m]
  KnotChain chain;                              // the curve sampled every knot_spacing
  Eigen::Vector3d radius_coefficients = Eigen::Vector3d::Zero();  // degree-2 Bernstein in s
  struct TagRadius {
    int id;
    double s, radius;  // closest point on the chain, distance from it [m]
  };
  std::vector<TagRadius> tag_radii;
  double RadiusAt(double s) const;  // the fitted polynomial
};

// tags: T_M_tag by id, M gravity-aligned (z up). Errors when fewer than two pairs are found.
Status FitTagCentreline(const std::map<int, Pose>& tags, const TagCentrelineConfig& config,
                        TagCentreline* out);

}  // namespace tunnelsam

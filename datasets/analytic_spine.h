// An exact, piecewise spine made of straight pieces and circular arcs (tangent-continuous),
// used to build scene presets and as ground truth: the simulator samples its knots, and
// tests compare the Bezier knot chain against the analytic curve.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <vector>

#include "core/common/status.h"
#include "core/map/knot_chain.h"

namespace tunnelsam {

class AnalyticSpine {
 public:
  AnalyticSpine(const Eigen::Vector3d& start, const Eigen::Vector3d& direction);

  void AddStraight(double length);
  // Circular arc of `angle` [rad] with bend radius `radius`, turning the tangent about
  // `axis` (made perpendicular to the current tangent). E.g. axis -y pitches +x upwards.
  void AddArc(double angle, double radius, const Eigen::Vector3d& axis);

  double length() const { return total_; }
  Eigen::Vector3d Position(double s) const;
  Eigen::Vector3d Tangent(double s) const;
  // Curvature centre and bend radius at s (radius 0 on straight pieces).
  bool ArcAt(double s, Eigen::Vector3d* centre, Eigen::Vector3d* axis, double* radius) const;

  // Knots every chord l (config.chord) of straight-line distance along the curve, with the
  // exact tangents, and radius(s) from the callback.
  Status ToKnotChain(const MapConfig& config, const std::function<double(double)>& radius,
                     KnotChain* chain) const;

 private:
  struct Piece {
    double s0 = 0, length = 0;
    Eigen::Vector3d p0 = Eigen::Vector3d::Zero(), t0 = Eigen::Vector3d::UnitX();
    bool arc = false;
    Eigen::Vector3d axis = Eigen::Vector3d::UnitZ(), centre = Eigen::Vector3d::Zero();
    double radius = 0;
  };
  const Piece& PieceAt(double s) const;
  std::vector<Piece> pieces_;
  Eigen::Vector3d end_p_, end_t_;
  double total_ = 0;
};

}  // namespace tunnelsam

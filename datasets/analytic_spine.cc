#include "datasets/analytic_spine.h"

#include <Eigen/Geometry>
#include <cmath>

namespace tunnelsam {

AnalyticSpine::AnalyticSpine(const Eigen::Vector3d& start, const Eigen::Vector3d& direction)
    : end_p_(start), end_t_(direction.normalized()) {}

void AnalyticSpine::AddStraight(double length) {
  Piece p;
  p.s0 = total_;
  p.length = length;
  p.p0 = end_p_;
  p.t0 = end_t_;
  pieces_.push_back(p);
  end_p_ += length * end_t_;
  total_ += length;
}

void AnalyticSpine::AddArc(double angle, double radius, const Eigen::Vector3d& axis_in) {
  Piece p;
  p.s0 = total_;
  p.length = std::abs(angle) * radius;
  p.p0 = end_p_;
  p.t0 = end_t_;
  p.arc = true;
  Eigen::Vector3d a = axis_in - axis_in.dot(end_t_) * end_t_;
  a.normalize();
  if (angle < 0) a = -a;
  p.axis = a;
  p.radius = radius;
  p.centre = end_p_ + radius * a.cross(end_t_);
  pieces_.push_back(p);
  end_p_ = Position(total_ + p.length);
  end_t_ = Tangent(total_ + p.length);
  total_ += p.length;
}

const AnalyticSpine::Piece& AnalyticSpine::PieceAt(double s) const {
  for (size_t i = 0; i + 1 < pieces_.size(); ++i) {
    if (s < pieces_[i + 1].s0) return pieces_[i];
  }
  return pieces_.back();
}

Eigen::Vector3d AnalyticSpine::Position(double s) const {
  if (pieces_.empty()) return end_p_;
  const Piece& p = PieceAt(s);
  const double ds = s - p.s0;
  if (!p.arc) return p.p0 + ds * p.t0;
  const Eigen::AngleAxisd rot(ds / p.radius, p.axis);
  return p.centre + rot * (p.p0 - p.centre);
}

Eigen::Vector3d AnalyticSpine::Tangent(double s) const {
  if (pieces_.empty()) return end_t_;
  const Piece& p = PieceAt(s);
  if (!p.arc) return p.t0;
  return Eigen::AngleAxisd((s - p.s0) / p.radius, p.axis) * p.t0;
}

bool AnalyticSpine::ArcAt(double s, Eigen::Vector3d* centre, Eigen::Vector3d* axis,
                          double* radius) const {
  if (pieces_.empty()) return false;
  const Piece& p = PieceAt(s);
  *radius = p.arc ? p.radius : 0.0;
  if (p.arc) {
    *centre = p.centre;
    *axis = p.axis;
  }
  return p.arc;
}

Status AnalyticSpine::ToKnotChain(const MapConfig& config,
                                  const std::function<double(double)>& radius,
                                  KnotChain* chain) const {
  KnotChain c(config);
  const double l = config.chord;
  double s = 0;
  while (true) {
    Knot k;
    k.r = Position(s);
    k.t = Tangent(s);
    k.rho = radius(s);
    TS_RETURN_IF_ERROR(c.PushBack(k).WithContext("AnalyticSpine knot at s=" + std::to_string(s)));
    // Next knot: the arc length whose chord from the current knot is l (bisection; chord
    // grows monotonically with arc length for bends gentler than a half turn).
    double lo = s, hi = s + 2 * l;
    if (hi > total_) hi = total_;
    if ((Position(hi) - k.r).norm() < l * (1 - 1e-9)) break;  // less than a chord left
    for (int it = 0; it < 100; ++it) {
      const double m = 0.5 * (lo + hi);
      ((Position(m) - k.r).norm() < l ? lo : hi) = m;
    }
    s = 0.5 * (lo + hi);
  }
  *chain = std::move(c);
  return Status::Ok();
}

}  // namespace tunnelsam

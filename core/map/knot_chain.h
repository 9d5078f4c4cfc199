// The generalized cylinder (thesis ch. 7.2): an ordered chain of knots K = (r, t, rho) —
// spine point, unit spine tangent, radius — spaced by a nominal chord l. Between two
// adjacent knots the spine is ONE cubic Bezier segment whose inner control points lie on
// the knot tangents (thesis eq. 7.2-7.3 adapted to one cubic per segment, see
// docs/MAP.md); the radius is interpolated linearly in the same parameter. Each segment
// depends only on its two knots, so growing the chain at either end never changes the
// existing spine.
//
// Parameters: knots have stable integer ids (the first knot ever added is id 0; PushFront
// gives negative ids). The global spine parameter u runs over [front_id, back_id];
// segment k spans u in [k, k+1]. Arc length s is measured from knot id 0, so s of an
// existing point never changes when the chain grows.
#pragma once

#include <Eigen/Core>
#include <deque>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "core/common/status.h"

namespace tunnelsam {

struct Knot {
  Eigen::Vector3d r = Eigen::Vector3d::Zero();   // spine point [m]
  Eigen::Vector3d t = Eigen::Vector3d::UnitX();  // unit spine tangent, along increasing s
  double rho = 1.0;                              // tunnel radius [m]
};

// Configuration of the map geometry. Defaults suit a 3 m penstock.
struct MapConfig {
  double chord = 0.5;                 // nominal knot spacing l [m]
  double chord_tolerance = 0.5;       // accepted |r_new - r_last| / l - 1 when growing
  double alpha_p = 1.0;               // knot metric weight on position [1/m] (eq. 7.9)
  double alpha_o = 1.0;               // knot metric weight on orientation (eq. 7.9)
  double ambiguity_tolerance = 1e-4;  // closest points within this of the best are ties [m]
  int samples_per_segment = 8;        // seeds per segment for the closest-point search

  bool IsValid(std::string* why) const;
  template <class V>
  void Visit(V& v) {
    v("chord", chord, "nominal knot spacing l [m]");
    v("chord_tolerance", chord_tolerance, "accepted relative deviation of a new chord from l");
    v("alpha_p", alpha_p, "knot metric weight on position [1/m] (thesis eq. 7.9)");
    v("alpha_o", alpha_o, "knot metric weight on orientation (thesis eq. 7.9)");
    v("ambiguity_tolerance", ambiguity_tolerance, "closest-point ties within this [m]");
    v("samples_per_segment", samples_per_segment, "seeds per segment for closest point");
  }
};

// A point of the spine with everything a caller usually needs there.
struct SpinePoint {
  double u = 0;  // global spine parameter
  double s = 0;  // arc length from knot id 0 [m]
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  Eigen::Vector3d tangent = Eigen::Vector3d::UnitX();  // unit
  double radius = 0;
  double distance = 0;      // |query - position| (closest-point queries)
  bool ambiguous = false;   // several equally close spine points remained
  bool beyond_end = false;  // query projects past the first or last knot
  int num_candidates = 1;   // equally close candidates before disambiguation
};

// Restrictions for closest-point queries (the ordering rule of thesis §7.2.2).
struct ClosestPointQuery {
  std::optional<double> u_min;   // correspondences must not lie before this parameter
  std::optional<double> u_max;   // ... nor after this one
  std::optional<double> u_hint;  // prior (e.g. robot state): pick the tie nearest to it
};

// Robot position in the local frame A(s) (thesis §4.1.2).
struct LocalPosition {
  double s = 0, y = 0, z = 0;
  double axial_offset = 0;  // residual along A_x (non-zero only beyond the chain ends)
  bool ambiguous = false;
  bool beyond_end = false;
};

struct RayHit {
  double range = 0;  // distance along the unit ray [m]
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();  // unit surface normal, pointing inwards
  double u = 0, s = 0;
};

struct TriangleMesh {
  std::vector<Eigen::Vector3f> vertices;
  std::vector<Eigen::Vector3i> faces;
};

class KnotChain {
 public:
  explicit KnotChain(MapConfig config = MapConfig());

  const MapConfig& config() const { return config_; }
  double chord() const { return config_.chord; }
  size_t size() const { return knots_.size(); }
  bool empty() const { return knots_.empty(); }
  int front_id() const { return front_id_; }
  int back_id() const { return front_id_ + static_cast<int>(knots_.size()) - 1; }
  const Knot& knot(int id) const { return knots_.at(id - front_id_); }
  const std::deque<Knot>& knots() const { return knots_; }

  // Growing. The new knot must lie ahead of (behind) the end knot along its tangent, at
  // chord l within chord_tolerance, with a unit tangent and a positive radius.
  Status PushBack(const Knot& k);
  Status PushFront(const Knot& k);
  // Replaces a knot (estimators move knots); same checks against both neighbours.
  Status SetKnot(int id, const Knot& k);
  // Replaces several knots at once (by id), checked as the chain they make together: an
  // estimator that slid a run of knots along the spine moves each by more than its chord's
  // tolerance relative to its old neighbours, so one SetKnot after another would reject
  // them. All or nothing: on an error (naming the knot pair) the chain is unchanged.
  Status SetKnots(const std::map<int, Knot>& knots);

  // Evaluation at a global parameter u (clamped to [front_id, back_id]).
  Eigen::Vector3d Position(double u) const;
  Eigen::Vector3d Derivative(double u) const;        // dB/du
  Eigen::Vector3d SecondDerivative(double u) const;  // d2B/du2
  Eigen::Vector3d Tangent(double u) const;           // unit
  double Radius(double u) const;
  double Curvature(double u) const;  // 1/m
  SpinePoint At(double u) const;

  // Arc length (from knot id 0) and its inverse; exact to ~1e-12 m (Gauss-Legendre).
  double ArcLength(double u) const;
  double ParameterAtArcLength(double s) const;
  double s_front() const { return cum_s_.empty() ? 0.0 : cum_s_.front(); }
  double s_back() const { return cum_s_.empty() ? 0.0 : cum_s_.back(); }
  double length() const { return s_back() - s_front(); }
  SpinePoint AtArcLength(double s) const { return At(ParameterAtArcLength(s)); }

  // All local minima of |q - B(u)| over the chain (each a SpinePoint with distance).
  std::vector<SpinePoint> ClosestCandidates(const Eigen::Vector3d& q) const;
  // The closest spine point, disambiguated by the query's ordering bounds and hint
  // (thesis §7.2.2); `ambiguous` is set when ties remain (the thesis discards those).
  SpinePoint ClosestPoint(const Eigen::Vector3d& q, const ClosestPointQuery& query = {}) const;
  // Closest points of an ordered sequence of queries whose correspondences must follow
  // the same order along the spine: ties are resolved against the unambiguous neighbours.
  std::vector<SpinePoint> ClosestPointsOrdered(const std::vector<Eigen::Vector3d>& qs) const;
  // Newton refinement from a nearby parameter (fast path for tracking, e.g. ray marching).
  double ClosestParameterLocal(const Eigen::Vector3d& q, double u0) const;

  // Knot distance metric (thesis eq. 7.9) and the closest spine point to a knot under it
  // (eq. 7.10).
  static double KnotDistance(const Knot& a, const Knot& b, double alpha_p, double alpha_o);
  SpinePoint ClosestToKnot(const Knot& k, const ClosestPointQuery& query = {}) const;

  // Local frames (thesis §4.1.2), columns are the frame axes in W.
  // A(s): x along the tangent, y = x * g normalised, z = x * y. G(s): A rotated about y so
  // that z = -g. For a vertical tangent (shaft) y falls back to continuity with W's y axis.
  Eigen::Matrix3d FrameA(double u) const;
  Eigen::Matrix3d FrameG(double u) const;

  // World point <-> (s, y, z) in A(s); attitude <-> (roll, pitch, yaw) of R_G_B.
  LocalPosition ToLocal(const Eigen::Vector3d& p_W, const ClosestPointQuery& query = {}) const;
  Eigen::Vector3d FromLocal(double s, double y, double z) const;
  Eigen::Vector3d LocalAttitude(double s, const Eigen::Matrix3d& R_W_B) const;
  Eigen::Matrix3d FromLocalAttitude(double s, const Eigen::Vector3d& rpy) const;

  // First intersection of the ray o + lambda d (d unit) with the tunnel wall within
  // max_range; nullopt if it leaves through an open end or travels max_range.
  // `u_origin` (the closest spine parameter of o, if known) skips the global search, which
  // matters when casting many rays from one point (cameras, lidar).
  std::optional<RayHit> IntersectRay(const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                                     double max_range,
                                     std::optional<double> u_origin = std::nullopt) const;

  // The same intersection warm-started from a neighbouring ray's hit (range, parameter):
  // secant iterations on the wall function, accepted only if converged, inside the chain,
  // and the wall is still ahead at half and 90 % of the range (the first hit from inside a
  // tube); otherwise falls back to IntersectRay. For coherent rays (image rows, lidar
  // rings) this is several times faster.
  std::optional<RayHit> IntersectRayNear(const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                                         double max_range, double u_origin, double range_guess,
                                         double u_guess) const;

  // Tunnel surface mesh: rings every `ring_spacing` metres with `around` vertices each.
  TriangleMesh Mesh(double ring_spacing = 0.1, int around = 48) const;

  // Gravity direction used by the frames (unit, pointing down).
  static Eigen::Vector3d GravityDirection() { return Eigen::Vector3d(0, 0, -1); }

 private:
  struct Segment {
    Eigen::Vector3d P[4];
    double rho0 = 1, rho1 = 1;
    double length = 0;
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();  // bounding sphere of the control points
    double bound_radius = 0;
    Eigen::Vector3d Point(double f) const;
    Eigen::Vector3d D1(double f) const;
    Eigen::Vector3d D2(double f) const;
    double LengthTo(double f) const;
  };
  Status CheckNeighbour(const Knot& from, const Knot& to, const char* what) const;
  Segment MakeSegment(const Knot& a, const Knot& b) const;
  void RebuildArcLengths();
  // segment index (0-based into segments_) and local fraction for a global u.
  std::pair<int, double> Locate(double u) const;
  double RefineClosest(const Eigen::Vector3d& q, double lo, double hi) const;
  void CollectMinima(const Eigen::Vector3d& q, int seg_lo, int seg_hi,
                     std::vector<double>* us) const;
  std::vector<SpinePoint> CandidatesFromParameters(const Eigen::Vector3d& q,
                                                   std::vector<double> us) const;
  // Local minima that can be within the tie tolerance of the global one (pruned search).
  std::vector<SpinePoint> NearCandidates(const Eigen::Vector3d& q) const;

  MapConfig config_;
  std::deque<Knot> knots_;
  std::deque<Segment> segments_;  // segments_[i] joins knots_[i] and knots_[i+1]
  std::deque<double> cum_s_;      // arc length of each knot from knot id 0
  int front_id_ = 0;
};

}  // namespace tunnelsam

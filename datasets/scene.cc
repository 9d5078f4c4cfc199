#include "datasets/scene.h"

#include <apriltag/apriltag.h>
#include <apriltag/tag36h11.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "datasets/analytic_spine.h"
#include "datasets/hash.h"

namespace tunnelsam {
namespace {

// Ray against a capped finite cylinder; the first positive hit.
std::optional<std::pair<double, Eigen::Vector3d>> HitCylinder(const SceneCylinder& c,
                                                              const Eigen::Vector3d& o,
                                                              const Eigen::Vector3d& d) {
  const Eigen::Vector3d axis = c.b - c.a;
  const double h = axis.norm();
  const Eigen::Vector3d w = axis / h;
  const Eigen::Vector3d oc = o - c.a;
  const Eigen::Vector3d dp = d - d.dot(w) * w, op = oc - oc.dot(w) * w;
  double best = 1e300;
  Eigen::Vector3d n = Eigen::Vector3d::Zero();
  const double A = dp.squaredNorm(), B = 2 * dp.dot(op), C = op.squaredNorm() - c.radius * c.radius;
  if (A > 1e-15) {
    const double disc = B * B - 4 * A * C;
    if (disc >= 0) {
      for (double lam : {(-B - std::sqrt(disc)) / (2 * A), (-B + std::sqrt(disc)) / (2 * A)}) {
        const double along = (oc + lam * d).dot(w);
        if (lam > 1e-9 && along >= 0 && along <= h && lam < best) {
          best = lam;
          n = (op + lam * dp) / c.radius;
          break;
        }
      }
    }
  }
  for (int cap = 0; cap < 2; ++cap) {
    const Eigen::Vector3d p0 = cap ? c.b : c.a;
    const double dn = d.dot(w);
    if (std::abs(dn) < 1e-15) continue;
    const double lam = (p0 - o).dot(w) / dn;
    if (lam > 1e-9 && lam < best) {
      const Eigen::Vector3d q = o + lam * d - p0;
      if ((q - q.dot(w) * w).norm() <= c.radius) {
        best = lam;
        n = cap ? w : Eigen::Vector3d(-w);
      }
    }
  }
  if (best == 1e300) return std::nullopt;
  if (n.dot(d) > 0) n = -n;
  return std::make_pair(best, n);
}

}  // namespace

const char* MaterialName(Material m) {
  switch (m) {
    case Material::kWall:
      return "wall";
    case Material::kGate:
      return "gate";
    case Material::kPerson:
      return "person";
    case Material::kScaffold:
      return "scaffold";
    case Material::kTag:
      return "tag";
    case Material::kCorridor:
      return "corridor";
  }
  return "?";
}

bool SceneConfig::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = "scene: " + m;
    return false;
  };
  if (preset != "center-hill" && preset != "glen-canyon" && preset != "corridor" &&
      preset != "straight") {
    return fail("unknown preset '" + preset + "' (center-hill, glen-canyon, corridor, straight)");
  }
  if (!(diameter > 0.3 && diameter < 50)) return fail("diameter must be in (0.3, 50) m");
  if (!(horizontal_length >= 2)) return fail("horizontal_length must be >= 2 m");
  if (!(incline_length >= 0 && incline_deg >= 0 && incline_deg <= 85)) {
    return fail("incline_length >= 0 and incline_deg in [0, 85]");
  }
  if (!(bend_radius > diameter / 2)) return fail("bend_radius must exceed the tunnel radius");
  if (!(cone_length >= 0 && cone_length < horizontal_length)) {
    return fail("cone_length must be in [0, horizontal_length)");
  }
  if (!(cone_end_diameter > 0.2 && cone_end_diameter <= diameter)) {
    return fail("cone_end_diameter must be in (0.2, diameter]");
  }
  if (!(corridor_width > 0.5 && corridor_height > 0.5)) return fail("corridor sizes > 0.5 m");
  if (!(chord > 0.05 && chord <= 2)) return fail("chord must be in (0.05, 2] m");
  if (people < 0 || scaffolds < 0 || random_tags < 0 || random_tags > 500) {
    return fail("clutter counts must be >= 0 (random_tags <= 500)");
  }
  if (!(drain_width >= 0 && wet_fraction >= 0 && wet_fraction <= 1)) {
    return fail("drain_width >= 0 and wet_fraction in [0, 1]");
  }
  if (!(tag_size > 0.01 && tag_line_spacing > tag_size && tag_line_length >= 0)) {
    return fail("tag_size > 0.01 m and tag_line_spacing > tag_size");
  }
  if (!(std::abs(tag_line_theta_deg) <= 360)) return fail("tag_line_theta_deg in [-360, 360]");
  if (tag_line_mirror && std::abs(std::remainder(tag_line_theta_deg - 90, 180)) < 10) {
    return fail("tag_line_mirror needs tag_line_theta_deg at least 10 deg off the crown/floor");
  }
  return true;
}

Status SceneConfig::FromPreset(const std::string& name, SceneConfig* out) {
  SceneConfig c;
  c.preset = name;
  if (name == "center-hill") {
    // Defaults above: thesis ch. 6-8, Center Hill Dam penstock.
  } else if (name == "glen-canyon") {
    c.diameter = 5.0;
    c.horizontal_length = 10;
    c.incline_deg = 60;
    c.incline_length = 230;
    c.bend_radius = 25;
    c.cone_length = 0;
    c.people = 0;
    c.scaffolds = 1;
    c.tag_line_length = 0;
    c.random_tags = 20;
  } else if (name == "corridor") {
    c.horizontal_length = 42;
    c.incline_length = 0;
    c.cone_length = 0;
    c.drain_width = 0;
    c.wet_fraction = 0;
    c.diameter = 2.5;
    c.tag_line_length = 0;
    c.random_tags = 0;
  } else if (name == "straight") {
    c.horizontal_length = 30;
    c.incline_length = 0;
    c.cone_length = 0;
    c.gate = false;
    c.people = 0;
    c.scaffolds = 0;
    c.drain_width = 0;
    c.wet_fraction = 0;
    c.tag_line_length = 0;
    c.random_tags = 0;
  } else {
    return Status::Error("unknown scene preset '" + name +
                         "' (center-hill, glen-canyon, corridor, straight)");
  }
  *out = c;
  return Status::Ok();
}

Status Scene::Build(const SceneConfig& config, uint64_t seed, Scene* out) {
  std::string why;
  if (!config.IsValid(&why)) return Status::Error(why);
  Scene sc;
  sc.config_ = config;
  sc.seed_ = seed;
  const bool rect = config.preset == "corridor";
  const double rho =
      rect ? 0.5 * std::min(config.corridor_width, config.corridor_height) : 0.5 * config.diameter;
  AnalyticSpine spine(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX());
  spine.AddStraight(config.horizontal_length);
  if (!rect && config.incline_length > 0 && config.incline_deg > 0) {
    spine.AddArc(config.incline_deg * M_PI / 180, config.bend_radius, -Eigen::Vector3d::UnitY());
    spine.AddStraight(config.incline_length);
  }
  MapConfig mc;
  mc.chord = config.chord;
  const double r_end = 0.5 * config.cone_end_diameter;
  auto radius = [&](double s) {
    if (rect || s >= config.cone_length || config.cone_length <= 0) return rho;
    return r_end + (rho - r_end) * s / config.cone_length;
  };
  TS_RETURN_IF_ERROR(spine.ToKnotChain(mc, radius, &sc.spine_));
  sc.drain_half_angle_ = 0.5 * config.drain_width / rho;

  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uni(0, 1);
  const double s_lo = config.cone_length + 2.0;
  const double s_hi = std::max(s_lo + 1.0, config.horizontal_length - 3.0);
  auto floor_at = [&](double s, double y) {  // a floor point at lateral offset y (level section)
    const double z = rect ? -0.5 * config.corridor_height : -std::sqrt(rho * rho - y * y);
    return sc.spine_.FromLocal(s, y, z);
  };
  const double half_w = rect ? 0.5 * config.corridor_width : rho;
  // People: 1.75 m tall cylinders standing near a wall on the level section.
  for (int i = 0; i < config.people; ++i) {
    const double s = s_lo + (s_hi - s_lo) * uni(rng);
    const double y = (uni(rng) < 0.5 ? -1 : 1) * (half_w - 0.45);
    SceneCylinder c;
    c.a = floor_at(s, y);
    const double top =
        rect ? 1.75
             : std::min(1.75,
                        -c.a.z() + std::sqrt(rho * rho - std::pow(std::abs(y) + 0.2, 2)) - 0.1);
    c.b = c.a + Eigen::Vector3d(0, 0, top);
    c.radius = 0.2;
    c.material = Material::kPerson;
    sc.obstacles_.push_back(c);
  }
  // Scaffolding: two uprights 1.5 m apart and two rails, near a wall.
  for (int i = 0; i < config.scaffolds; ++i) {
    const double s = s_lo + (s_hi - s_lo - 1.5) * uni(rng);
    const double y = (uni(rng) < 0.5 ? -1 : 1) * (half_w - 0.3);
    const Eigen::Vector3d f0 = floor_at(s, y), f1 = floor_at(s + 1.5, y);
    const double height =
        rect
            ? 2.0
            : std::min(2.0, -f0.z() + std::sqrt(rho * rho - std::pow(std::abs(y) + 0.05, 2)) - 0.1);
    const Eigen::Vector3d up(0, 0, height);
    for (const auto& [a, b] :
         {std::make_pair(f0, Eigen::Vector3d(f0 + up)),
          std::make_pair(f1, Eigen::Vector3d(f1 + up)),
          std::make_pair(Eigen::Vector3d(f0 + up), Eigen::Vector3d(f1 + up)),
          std::make_pair(Eigen::Vector3d(f0 + 0.5 * up), Eigen::Vector3d(f1 + 0.5 * up))}) {
      SceneCylinder c;
      c.a = a;
      c.b = b;
      c.radius = 0.025;
      c.material = Material::kScaffold;
      sc.obstacles_.push_back(c);
    }
  }
  // Tags: a level line along the level section at tag_line_theta_deg around the wall (the
  // default 90 deg: +A_z, the crown; the tags face down), its mirror image on the other side
  // when asked (ids interleaved along s), then random ones.
  auto wall_tag = [&](double s, double theta, double spin) {
    const double u = sc.spine_.ParameterAtArcLength(s);
    const Eigen::Matrix3d A = sc.spine_.FrameA(u);
    const Eigen::Vector3d radial = std::cos(theta) * A.col(1) + std::sin(theta) * A.col(2);
    Eigen::Vector3d centre, z;
    if (rect) {
      // Corridor: on the side wall facing +-y.
      const double side = std::cos(theta) >= 0 ? 1 : -1;
      centre = sc.spine_.Position(u) + side * (half_w - 0.002) * A.col(1) +
               std::clamp(std::sin(theta), -0.4, 0.4) * config.corridor_height * A.col(2);
      z = -side * A.col(1);
    } else {
      // A flat tag touching a curved wall at its centre would poke through it at the edges
      // (the tangent plane lies outside the tube): set it in by the sagitta of its
      // half-diagonal, as a plate standing off the wall.
      const double r = sc.spine_.Radius(u);
      const double half_diag = 0.5 * std::sqrt(2.0) * config.tag_size * 10.0 / 8.0;
      const double sagitta = r - std::sqrt(std::max(0.0, r * r - half_diag * half_diag));
      centre = sc.spine_.Position(u) + (r - sagitta - 0.002) * radial;
      z = -radial;
    }
    // y up (world z) projected onto the tag plane, unless that is degenerate (ceiling/floor).
    Eigen::Vector3d y = Eigen::Vector3d::UnitZ() - Eigen::Vector3d::UnitZ().dot(z) * z;
    if (y.norm() < 0.3) y = A.col(0) - A.col(0).dot(z) * z;
    y.normalize();
    const Eigen::Matrix3d R0 = (Eigen::Matrix3d() << y.cross(z), y, z).finished();
    SceneTag t;
    t.id = static_cast<int>(sc.tags_.size());
    t.size = config.tag_size;
    t.T_W_tag =
        Pose(Eigen::Matrix3d(R0 * Eigen::AngleAxisd(spin, Eigen::Vector3d::UnitZ())), centre);
    sc.tags_.push_back(t);
  };
  if (config.tag_line_length > 0) {
    for (double s = s_lo;
         s <= std::min(s_lo + config.tag_line_length, config.horizontal_length - 1);
         s += config.tag_line_spacing) {
      const double theta = config.tag_line_theta_deg * M_PI / 180;
      wall_tag(s, theta, 0.0);
      if (config.tag_line_mirror) wall_tag(s, M_PI - theta, 0.0);
    }
  }
  const double L = sc.spine_.length();
  for (int i = 0; i < config.random_tags; ++i) {
    double theta;
    do theta = 2 * M_PI * uni(rng) - M_PI;
    while (std::abs(std::remainder(theta + M_PI / 2, 2 * M_PI)) < 0.6);
    wall_tag(1.0 + (L - 2.0) * uni(rng), theta, 2 * M_PI * uni(rng));
  }
  // Arc-length intervals for culling: a ray inside the tube that hits the wall at s_hit can
  // only meet objects between its origin's s and s_hit (plus a margin for bends).
  for (SceneTag& t : sc.tags_) {
    const double s0 = sc.spine_.ClosestPoint(t.T_W_tag.p).s;
    t.s_lo = s0 - t.size;
    t.s_hi = s0 + t.size;
  }
  for (SceneCylinder& c : sc.obstacles_) {
    const double sa = sc.spine_.ClosestPoint(c.a).s, sb = sc.spine_.ClosestPoint(c.b).s;
    c.s_lo = std::min(sa, sb) - c.radius;
    c.s_hi = std::max(sa, sb) + c.radius;
  }
  apriltag_family_t* fam = tag36h11_create();
  sc.tag_total_width_ = fam->total_width;
  sc.tag_border_width_ = fam->width_at_border;
  if (static_cast<int>(sc.tags_.size()) > static_cast<int>(fam->ncodes)) {
    tag36h11_destroy(fam);
    return Status::Error("scene: more tags than tag36h11 codes");
  }
  for (const SceneTag& t : sc.tags_) {
    image_u8_t* im = apriltag_to_image(fam, t.id);
    std::vector<uint8_t> bm(static_cast<size_t>(im->width) * im->height);
    for (int r = 0; r < im->height; ++r) {
      for (int c = 0; c < im->width; ++c) bm[r * im->width + c] = im->buf[r * im->stride + c];
    }
    image_u8_destroy(im);
    sc.bitmaps_.push_back(std::move(bm));
  }
  tag36h11_destroy(fam);
  *out = std::move(sc);
  return Status::Ok();
}

std::array<Eigen::Vector3d, 4> Scene::TagCorners(int i) const {
  const SceneTag& t = tags_.at(i);
  const double h = 0.5 * t.size;
  return {t.T_W_tag * Eigen::Vector3d(-h, -h, 0), t.T_W_tag * Eigen::Vector3d(h, -h, 0),
          t.T_W_tag * Eigen::Vector3d(h, h, 0), t.T_W_tag * Eigen::Vector3d(-h, h, 0)};
}

bool Scene::InDrain(double theta) const {
  return drain_half_angle_ > 0 &&
         std::abs(std::remainder(theta + M_PI / 2, 2 * M_PI)) < drain_half_angle_;
}

bool Scene::InWetPatch(double s, double theta) const {
  if (config_.wet_fraction <= 0) return false;
  const int64_t is = static_cast<int64_t>(std::floor(s / 0.7));
  const int64_t it = static_cast<int64_t>(std::floor((theta + M_PI) / 0.35));
  const uint64_t h = Mix64(seed_ ^ 0x5eedULL ^ Mix64(static_cast<uint64_t>(is) * 1000003ULL + it));
  if ((h >> 11) * (1.0 / 9007199254740992.0) >= 2 * config_.wet_fraction) return false;
  // A blob inside the cell (about half its area), wobbly from a second hash.
  const double fs = s / 0.7 - is - 0.5, ft = (theta + M_PI) / 0.35 - it - 0.5;
  const double wobble = 0.03 * std::sin(9 * fs + (Mix64(h) & 7)) * std::cos(7 * ft);
  return fs * fs + ft * ft < 0.16 + wobble;
}

void Scene::WallCoordinates(SceneHit* h) const {
  const Eigen::Matrix3d A = spine_.FrameA(h->u);
  const Eigen::Vector3d off = h->point - spine_.Position(h->u);
  h->s = spine_.ArcLength(h->u);
  h->theta = std::atan2(off.dot(A.col(2)), off.dot(A.col(1)));
  h->drain = InDrain(h->theta);
  h->wet = InWetPatch(h->s, h->theta);
}

void RayHint::Update(const std::optional<SceneHit>& h) {
  has_neighbour = h && (h->material == Material::kWall);
  if (has_neighbour) {
    neighbour_range = h->range;
    neighbour_u = h->u;
  }
}

std::optional<SceneHit> Scene::Intersect(const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                                         double max_range, const RayHint& hint) const {
  const std::optional<double> u_origin = hint.u_origin;
  std::optional<SceneHit> best;
  const Knot& end = spine_.knot(spine_.back_id());
  if (rectangular()) {
    // Box interior in the straight corridor's frame: x along the spine from its start.
    const Knot& k0 = spine_.knot(spine_.front_id());
    const Eigen::Matrix3d A = spine_.FrameA(spine_.front_id());
    const Eigen::Vector3d ol = A.transpose() * (o - k0.r), dl = A.transpose() * d;
    const double half[3] = {0, 0.5 * config_.corridor_width, 0.5 * config_.corridor_height};
    double lam = 1e300;
    int axis = -1;
    for (int i = 1; i < 3; ++i) {
      if (std::abs(dl[i]) < 1e-15) continue;
      const double l = ((dl[i] > 0 ? half[i] : -half[i]) - ol[i]) / dl[i];
      if (l > 0 && l < lam) lam = l, axis = i;
    }
    if (dl.x() > 1e-15 && config_.gate) {
      const double l = (spine_.length() - ol.x()) / dl.x();
      if (l > 0 && l < lam) lam = l, axis = 0;
    }
    const double x_hit = ol.x() + lam * dl.x();
    if (axis >= 0 && lam <= max_range && x_hit >= 0 && x_hit <= spine_.length() + 1e-9) {
      SceneHit h;
      h.range = lam;
      h.point = o + lam * d;
      Eigen::Vector3d nl = Eigen::Vector3d::Zero();
      nl[axis] = dl[axis] > 0 ? -1 : 1;
      h.normal = A * nl;
      h.material = axis == 0 ? Material::kGate : Material::kCorridor;
      h.u = spine_.ParameterAtArcLength(std::clamp(x_hit, 0.0, spine_.length()));
      WallCoordinates(&h);
      best = h;
    }
  } else {
    const auto w = hint.has_neighbour && u_origin
                       ? spine_.IntersectRayNear(o, d, max_range, *u_origin, hint.neighbour_range,
                                                 hint.neighbour_u)
                       : spine_.IntersectRay(o, d, max_range, u_origin);
    if (w) {
      SceneHit h;
      h.range = w->range;
      h.point = w->point;
      h.normal = w->normal;
      h.u = w->u;
      h.material = Material::kWall;
      WallCoordinates(&h);
      best = h;
    }
    // The gate: a flat wall across the top end.
    const double dn = d.dot(end.t);
    if (config_.gate && dn > 1e-12) {
      const double lam = (end.r - o).dot(end.t) / dn;
      const Eigen::Vector3d q = o + lam * d;
      if (lam > 0 && lam <= max_range && (!best || lam < best->range) &&
          (q - end.r).norm() <= end.rho + 1e-6) {
        SceneHit h;
        h.range = lam;
        h.point = q;
        h.normal = -end.t;
        h.material = Material::kGate;
        h.u = spine_.back_id();
        WallCoordinates(&h);
        best = h;
      }
    }
  }
  // The arc-length window this ray can reach before the wall (everything if unknown).
  double win_lo = -1e300, win_hi = 1e300;
  if (hint.s_origin && best && best->material != Material::kGate) {
    constexpr double kMargin = 1.0;
    win_lo = std::min(*hint.s_origin, best->s) - kMargin;
    win_hi = std::max(*hint.s_origin, best->s) + kMargin;
  } else if (hint.s_origin && u_origin && !best) {
    const double ahead = d.dot(spine_.Tangent(*u_origin));
    if (ahead > 0)
      win_lo = *hint.s_origin - 1.0;
    else
      win_hi = *hint.s_origin + 1.0;
  }
  for (const SceneCylinder& c : obstacles_) {
    if (c.s_hi < win_lo || c.s_lo > win_hi) continue;
    const auto hit = HitCylinder(c, o, d);
    if (hit && hit->first <= max_range && (!best || hit->first < best->range)) {
      SceneHit h;
      h.range = hit->first;
      h.point = o + hit->first * d;
      h.normal = hit->second;
      h.material = c.material;
      h.u = best ? best->u : (u_origin ? *u_origin : spine_.front_id());
      best = h;
    }
  }
  const double cell = config_.tag_size / tag_border_width_;
  const double half = 0.5 * tag_total_width_ * cell;
  for (size_t i = 0; i < tags_.size(); ++i) {
    if (tags_[i].s_hi < win_lo || tags_[i].s_lo > win_hi) continue;
    const Pose& T = tags_[i].T_W_tag;
    const Eigen::Vector3d z = T.q * Eigen::Vector3d::UnitZ();
    const double dz = d.dot(z);
    if (dz >= -1e-12) continue;  // seen from behind or edge-on
    const Eigen::Vector3d oc = T.p - o;
    const double along = oc.dot(d);
    if (along <= 0 || (oc - along * d).squaredNorm() > 2 * half * half) continue;
    const double lam = oc.dot(z) / dz;
    if (lam <= 0 || lam > max_range || (best && lam >= best->range)) continue;
    const Eigen::Vector3d local = T.q.conjugate() * (o + lam * d - T.p);
    if (std::abs(local.x()) > half || std::abs(local.y()) > half) continue;
    const int col = std::clamp(static_cast<int>(std::floor((local.x() + half) / cell)), 0,
                               tag_total_width_ - 1);
    const int row = std::clamp(static_cast<int>(std::floor((half - local.y()) / cell)), 0,
                               tag_total_width_ - 1);
    SceneHit h;
    h.range = lam;
    h.point = o + lam * d;
    h.normal = z;
    h.material = Material::kTag;
    h.tag = static_cast<int>(i);
    h.tag_value = bitmaps_[i][row * tag_total_width_ + col];
    h.u = best ? best->u : spine_.front_id();
    h.s = best ? best->s : 0;
    best = h;
  }
  return best;
}

}  // namespace tunnelsam

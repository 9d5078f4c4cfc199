// Simulated tunnel scenes: a generalized cylinder (or a rectangular corridor) with a flat
// gate at its top end, a converging cone at its bottom end, clutter (scaffolding poles,
// standing people), floor drainage strip and wet patches, and AprilTags on the wall. Ray
// casting returns what a sensor ray hits: range, normal, material, wall coordinates and,
// for tags, the bitmap cell.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/geometry/se3.h"
#include "core/map/knot_chain.h"

namespace tunnelsam {

enum class Material : uint8_t { kWall, kGate, kPerson, kScaffold, kTag, kCorridor };
const char* MaterialName(Material m);

struct SceneConfig {
  std::string preset = "center-hill";  // center-hill | glen-canyon | corridor | straight
  double diameter = 3.0;               // tunnel diameter [m]
  double horizontal_length = 45;       // level section [m]
  double incline_deg = 30;             // incline angle [deg]
  double incline_length = 42;          // inclined section [m]
  double bend_radius = 12;             // radius of the level-to-incline bend [m]
  double cone_length = 6;              // converging cone at the bottom end [m] (0 = none)
  double cone_end_diameter = 2.4;      // diameter at the bottom end of the cone [m]
  bool gate = true;                    // flat wall closing the top end
  double corridor_width = 2.5;         // corridor preset: width [m]
  double corridor_height = 3.0;        // corridor preset: height [m]
  double chord = 0.5;                  // knot spacing of the true map [m]
  int people = 2;                      // standing people near the walls
  int scaffolds = 2;                   // scaffolding frames near the walls
  double drain_width = 0.25;           // floor drainage strip width [m] (0 = none)
  double wet_fraction = 0.08;          // fraction of the wall in wet patches
  double tag_size = 0.165;             // black-square edge of the AprilTags [m]
  double tag_line_spacing = 1.0;       // tags on a level line along the level section [m]
  double tag_line_length = 20;         // length of that line [m] (0 = none)
  // Where the line runs around the wall: 90 = the crown (ceiling); 0 = the left wall at
  // spine height (+A_y side), angles from +A_y towards +A_z.
  double tag_line_theta_deg = 90;
  // A second level line mirrored across the vertical plane through the spine (at
  // 180 - theta): the thesis's tags on both sides, whose opposite normals give the
  // centreline (ch. 8.3).
  bool tag_line_mirror = false;
  int random_tags = 12;  // tags scattered over the walls

  bool IsValid(std::string* why) const;
  // Applies a preset's geometry (call before overriding fields).
  static Status FromPreset(const std::string& name, SceneConfig* out);
  template <class V>
  void Visit(V& v) {
    v("preset", preset, "center-hill | glen-canyon | corridor | straight");
    v("diameter", diameter, "tunnel diameter [m]");
    v("horizontal_length", horizontal_length, "level section [m]");
    v("incline_deg", incline_deg, "incline angle [deg]");
    v("incline_length", incline_length, "inclined section [m]");
    v("bend_radius", bend_radius, "level-to-incline bend radius [m]");
    v("cone_length", cone_length, "converging cone at the bottom end [m]");
    v("cone_end_diameter", cone_end_diameter, "diameter at the cone's bottom end [m]");
    v("gate", gate, "flat wall closing the top end");
    v("corridor_width", corridor_width, "corridor width [m]");
    v("corridor_height", corridor_height, "corridor height [m]");
    v("chord", chord, "knot spacing of the true map [m]");
    v("people", people, "standing people near the walls");
    v("scaffolds", scaffolds, "scaffolding frames near the walls");
    v("drain_width", drain_width, "floor drainage strip width [m]");
    v("wet_fraction", wet_fraction, "fraction of the wall in wet patches");
    v("tag_size", tag_size, "AprilTag black-square edge [m]");
    v("tag_line_spacing", tag_line_spacing, "spacing of the level tag line [m]");
    v("tag_line_length", tag_line_length, "length of the level tag line [m]");
    v("tag_line_theta_deg", tag_line_theta_deg,
      "position of the line around the wall [deg]: 90 crown, 0 left wall, 180 right wall");
    v("tag_line_mirror", tag_line_mirror,
      "a second line at 180 - theta (tags on both sides, for the tag centreline)");
    v("random_tags", random_tags, "tags scattered over the walls");
  }
};

struct SceneTag {
  int id = 0;
  double s_lo = 0, s_hi = 0;  // arc-length interval it occupies (for culling)
  Pose T_W_tag;  // TagSLAM frame: origin at the centre, z out of the face, x right, y up
  double size = 0.165;
};

// A finite cylinder from a to b (scaffolding pole, standing person).
struct SceneCylinder {
  Eigen::Vector3d a = Eigen::Vector3d::Zero(), b = Eigen::Vector3d::UnitZ();
  double radius = 0.1;
  Material material = Material::kScaffold;
  double s_lo = 0, s_hi = 0;  // arc-length interval it occupies (for culling)
};

struct SceneHit {
  double range = 0;
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();  // unit, facing the ray origin
  Material material = Material::kWall;
  double s = 0, theta = 0;  // wall coordinates (arc length, angle from A_y towards A_z)
  double u = 0;             // spine parameter of the hit (warm start for neighbours)
  int tag = -1;             // index into tags() for kTag
  uint8_t tag_value = 0;    // bitmap value of the tag cell that was hit
  bool drain = false, wet = false;
};

// Warm start for ray casting: the spine parameter of the ray origin, and optionally a
// neighbouring ray's wall hit (image row, lidar ring).
struct RayHint {
  std::optional<double> u_origin;
  std::optional<double> s_origin;  // arc length of u_origin: enables culling of clutter and tags
  bool has_neighbour = false;
  double neighbour_range = 0, neighbour_u = 0;
  void Update(const std::optional<struct SceneHit>& h);
};

class Scene {
 public:
  // Builds the scene of `config` (random clutter and tag placement from `seed`).
  static Status Build(const SceneConfig& config, uint64_t seed, Scene* out);

  const SceneConfig& config() const { return config_; }
  const KnotChain& spine() const { return spine_; }
  const std::vector<SceneTag>& tags() const { return tags_; }
  const std::vector<SceneCylinder>& obstacles() const { return obstacles_; }
  bool rectangular() const { return config_.preset == "corridor"; }

  // First surface hit by o + lambda d (d unit) within max_range. u_origin: spine parameter
  // closest to o (skips a global search when many rays share an origin).
  std::optional<SceneHit> Intersect(const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                                    double max_range, const RayHint& hint = {}) const;

  // Tag bitmap (total_width^2, row-major, row 0 at the tag's top) and its cell counts.
  const std::vector<uint8_t>& tag_bitmap(int tag) const { return bitmaps_.at(tag); }
  int tag_total_width() const { return tag_total_width_; }
  int tag_border_width() const { return tag_border_width_; }
  // Corners of the black square in W, TagSLAM order (bottom-left, bottom-right, top-right,
  // top-left).
  std::array<Eigen::Vector3d, 4> TagCorners(int tag) const;

  bool InDrain(double theta) const;
  bool InWetPatch(double s, double theta) const;

 private:
  void WallCoordinates(SceneHit* h) const;
  SceneConfig config_;
  uint64_t seed_ = 0;
  KnotChain spine_;
  std::vector<SceneTag> tags_;
  std::vector<std::vector<uint8_t>> bitmaps_;
  int tag_total_width_ = 10, tag_border_width_ = 8;
  std::vector<SceneCylinder> obstacles_;
  double drain_half_angle_ = 0;
};

}  // namespace tunnelsam

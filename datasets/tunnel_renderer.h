// Ray-cast camera images of a tunnel wall: the generalized-cylinder map, a camera model,
// a procedural low-contrast steel texture (ring seams, a weld line, rust spots) and an
// onboard LED light (falloff with range and incidence). The core of the camera simulator.
#pragma once

#include <cstdint>

#include "core/camera/camera_model.h"
#include "core/geometry/se3.h"
#include "core/io/image.h"
#include "core/map/knot_chain.h"

namespace tunnelsam {

struct TunnelRenderConfig {
  double max_range = 30.0;    // rays longer than this see black [m]
  double seam_spacing = 1.5;  // ring seams along the axis [m]
  double seam_width = 0.02;   // [m]
  double base_albedo = 0.35;  // steel reflectance
  double seam_albedo = 0.12;
  double rust_density = 0.15;  // fraction of wall cells with rust
  double rust_albedo = 0.22;
  double led_power = 1.5;    // intensity scale: albedo * cos(incidence) * power / r^2
  double gamma = 0.6;        // display gamma
  double noise_sigma = 2.0;  // additive pixel noise [grey levels]
  uint64_t seed = 1;         // noise and texture seed
};

// Albedo of the wall at arc length s and angle theta around the axis (theta = 0 along
// A(s)'s y axis).
double WallAlbedo(const TunnelRenderConfig& config, double s, double theta);

// Renders an image of `camera` at pose T_W_C. Pixels outside the valid field of view or
// masked out are 0.
GrayImage RenderTunnelImage(const KnotChain& chain, const CameraModel& camera, const Pose& T_W_C,
                            const TunnelRenderConfig& config, uint64_t frame_seed = 0);

}  // namespace tunnelsam

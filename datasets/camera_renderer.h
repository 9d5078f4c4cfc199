// Ray-cast camera images of a Scene: procedural low-contrast steel (ring seams with rivets,
// a bottom weld line, rust spots, peeled coating, wet patches), AprilTag bitmaps, clutter,
// lit by an LED at the camera (falloff with range and incidence), vignetting, pixel noise,
// optional mist that washes the image out (thesis §1.2).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/camera/camera_model.h"
#include "core/geometry/se3.h"
#include "core/io/image.h"
#include "datasets/scene.h"

namespace tunnelsam {

struct CameraRenderConfig {
  double max_range = 30.0;    // rays longer than this see black [m]
  double seam_spacing = 1.5;  // ring seams along the axis [m]
  double seam_width = 0.02;   // [m]
  double rivet_pitch = 0.12;  // rivets along the seams [m]
  double base_albedo = 0.35;  // steel
  double seam_albedo = 0.12;
  double rust_density = 0.15;  // fraction of 10 cm cells with a rust spot
  double rust_albedo = 0.22;
  double peel_density = 0.05;  // fraction of 40 cm cells with peeled (lighter) coating
  double wet_factor = 0.55;    // albedo multiplier on wet patches
  double led_power = 1.5;      // radiance = albedo * cos(incidence) * power / r^2
  double vignetting = 0.35;    // brightness loss at the edge of the field of view
  double gamma = 0.6;          // display gamma
  double noise_sigma = 2.0;    // additive pixel noise [grey levels]
  int supersample = 1;         // rays per pixel along each axis (anti-aliasing)
  uint64_t seed = 1;           // texture seed

  bool IsValid(std::string* why) const;
  template <class V>
  void Visit(V& v) {
    v("max_range", max_range, "camera rays longer than this see black [m]");
    v("seam_spacing", seam_spacing, "ring seams along the axis [m]");
    v("rivet_pitch", rivet_pitch, "rivet spacing along seams [m]");
    v("base_albedo", base_albedo, "steel reflectance");
    v("rust_density", rust_density, "fraction of wall cells with rust");
    v("peel_density", peel_density, "fraction of wall cells with peeled coating");
    v("wet_factor", wet_factor, "albedo multiplier on wet patches");
    v("led_power", led_power, "LED intensity scale");
    v("vignetting", vignetting, "brightness loss at the edge of the field of view");
    v("gamma", gamma, "display gamma");
    v("noise_sigma", noise_sigma, "pixel noise [grey levels]");
    v("supersample", supersample, "rays per pixel along each axis (anti-aliasing)");
  }
};

// Wall albedo at arc length s, angle theta around the axis (theta = -pi/2 at the floor).
double WallAlbedo(const CameraRenderConfig& c, double s, double theta, bool wet);

// Renders camera `cam` at pose T_W_C. `mist` in [0, 1] washes the image out. Pixels that
// are masked or outside the valid field of view are 0. `hits` (optional) receives each
// pixel's ray hit range (0 = none) for tests.
GrayImage RenderCameraImage(const Scene& scene, const CameraModel& cam, const Pose& T_W_C,
                            const CameraRenderConfig& config, uint64_t frame_seed,
                            double mist = 0.0, std::vector<float>* ranges = nullptr);

}  // namespace tunnelsam

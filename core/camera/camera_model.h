// Camera models: pinhole with radtan (OpenCV k1 k2 p1 p2 [k3]) or equidistant
// (Kannala-Brandt / OpenCV fisheye / Kalibr "equidistant", k1..k4) distortion.
// Projection is templated (ProjectPoint) so factors can use it with ceres::Jet; the class
// adds Jacobians, unprojection, validity (monotone distortion range, image bounds, mask).
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <string>
#include <vector>

#include "core/common/status.h"

namespace tunnelsam {

enum class DistortionModel { kNone, kRadtan, kEquidistant };

const char* DistortionModelName(DistortionModel m);
// Accepts Kalibr's names: "none", "radtan", "equidistant" (also "fisheye", "plumb_bob").
Status ParseDistortionModel(const std::string& name, DistortionModel* m);

// intr = [fx fy cx cy]; dist = 5 coefficients: radtan [k1 k2 p1 p2 k3], equidistant
// [k1 k2 k3 k4 (unused)]. Returns false where the model is undefined (radtan behind the
// camera, any model at the optical centre's antipode).
template <typename T>
bool ProjectPoint(DistortionModel model, const T* intr, const T* dist, const T* p, T* uv) {
  using std::atan2;
  using std::sqrt;
  T mx, my;
  if (model == DistortionModel::kEquidistant) {
    const T r2 = p[0] * p[0] + p[1] * p[1];
    if (r2 < T(1e-24)) {
      if (!(p[2] > T(0))) return false;
      mx = p[0] / p[2];
      my = p[1] / p[2];
    } else {
      const T r = sqrt(r2);
      const T th = atan2(r, p[2]);
      const T th2 = th * th;
      const T thd =
          th * (T(1) + th2 * (dist[0] + th2 * (dist[1] + th2 * (dist[2] + th2 * dist[3]))));
      mx = thd * p[0] / r;
      my = thd * p[1] / r;
    }
  } else {
    if (!(p[2] > T(1e-12))) return false;
    const T x = p[0] / p[2], y = p[1] / p[2];
    if (model == DistortionModel::kRadtan) {
      const T r2 = x * x + y * y;
      const T radial = T(1) + r2 * (dist[0] + r2 * (dist[1] + r2 * dist[4]));
      mx = x * radial + T(2) * dist[2] * x * y + dist[3] * (r2 + T(2) * x * x);
      my = y * radial + dist[2] * (r2 + T(2) * y * y) + T(2) * dist[3] * x * y;
    } else {
      mx = x;
      my = y;
    }
  }
  uv[0] = intr[0] * mx + intr[2];
  uv[1] = intr[1] * my + intr[3];
  return true;
}

class CameraModel {
 public:
  static constexpr int kNumIntrinsics = 4;
  static constexpr int kNumDistortion = 5;
  static constexpr int kNumParams = kNumIntrinsics + kNumDistortion;
  using ParamJacobian = Eigen::Matrix<double, 2, kNumParams>;

  CameraModel() = default;
  // Validates and precomputes the valid field of view. `distortion` has 0 (none), 4 or 5
  // (radtan) or 4 (equidistant) entries.
  static Status Create(DistortionModel model, const Eigen::Vector4d& intrinsics,
                       const std::vector<double>& distortion, int width, int height,
                       CameraModel* out);

  DistortionModel model() const { return model_; }
  int width() const { return width_; }
  int height() const { return height_; }
  const double* intrinsics() const { return intr_; }
  const double* distortion() const { return dist_; }
  std::vector<double> DistortionCoefficients() const;  // as given (4 or 5 values)
  // Largest angle from the optical axis for which projection is one-to-one [rad].
  double max_angle() const { return max_angle_; }

  // Projects p_C; false if outside the valid field of view (not checked: image bounds).
  bool Project(const Eigen::Vector3d& p_C, Eigen::Vector2d* uv,
               Eigen::Matrix<double, 2, 3>* J_uv_p = nullptr,
               ParamJacobian* J_uv_params = nullptr) const;
  // Unit ray of pixel uv; false if the pixel lies outside the valid field of view.
  // J_ray_uv is the derivative of the unit ray (orthogonal to the ray).
  bool Unproject(const Eigen::Vector2d& uv, Eigen::Vector3d* ray,
                 Eigen::Matrix<double, 3, 2>* J_ray_uv = nullptr) const;

  // The same lens at another resolution (factor f): focal lengths scale by f, the principal
  // point with pixel centres kept ((c + 0.5) f - 0.5); distortion is unchanged.
  Status Scaled(double f, CameraModel* out) const;

  bool InImage(const Eigen::Vector2d& uv, double border = 0) const;
  // Mask: row-major width*height bytes, > 127 = usable (Kalibr/tunnelsam masks, white
  // = usable). An empty mask means every pixel is usable.
  Status SetMask(int width, int height, std::vector<uint8_t> mask);
  bool has_mask() const { return !mask_.empty(); }
  // In the image, inside the valid field of view and not masked.
  bool IsUsable(const Eigen::Vector2d& uv) const;
  // In the image and not masked (no field-of-view test: callers that unproject anyway).
  bool MaskAllows(const Eigen::Vector2d& uv) const;

 private:
  bool AnalyticPointJacobian(const Eigen::Vector3d& p, Eigen::Vector2d* uv,
                             Eigen::Matrix<double, 2, 3>* J) const;
  DistortionModel model_ = DistortionModel::kNone;
  int width_ = 0, height_ = 0;
  int num_dist_ = 0;
  double intr_[4] = {1, 1, 0, 0};
  double dist_[5] = {0, 0, 0, 0, 0};
  double max_angle_ = M_PI / 2;
  double cos_max_angle_ = 0;  // cos(max_angle_): the validity test without an atan2
  double max_radius_ = 1e9;   // radtan: largest undistorted radius where r_d(r) increases
  std::vector<uint8_t> mask_;
};

}  // namespace tunnelsam

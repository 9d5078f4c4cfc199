#include "core/camera/camera_model.h"

#include <ceres/jet.h>

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <sstream>

namespace tunnelsam {

const char* DistortionModelName(DistortionModel m) {
  switch (m) {
    case DistortionModel::kNone:
      return "none";
    case DistortionModel::kRadtan:
      return "radtan";
    case DistortionModel::kEquidistant:
      return "equidistant";
  }
  return "?";
}

Status ParseDistortionModel(const std::string& name, DistortionModel* m) {
  if (name == "none")
    *m = DistortionModel::kNone;
  else if (name == "radtan" || name == "plumb_bob")
    *m = DistortionModel::kRadtan;
  else if (name == "equidistant" || name == "fisheye")
    *m = DistortionModel::kEquidistant;
  else
    return Status::Error("unknown distortion_model '" + name +
                         "' (expected none, radtan or equidistant)");
  return Status::Ok();
}

Status CameraModel::Create(DistortionModel model, const Eigen::Vector4d& intrinsics,
                           const std::vector<double>& distortion, int width, int height,
                           CameraModel* out) {
  CameraModel c;
  if (!intrinsics.allFinite() || intrinsics[0] <= 0 || intrinsics[1] <= 0) {
    return Status::Error("intrinsics [fx fy cx cy] must be finite with fx, fy > 0");
  }
  if (width <= 0 || height <= 0) return Status::Error("resolution must be positive");
  const size_t n = distortion.size();
  const bool ok_n = (model == DistortionModel::kNone && n == 0) ||
                    (model == DistortionModel::kRadtan && (n == 4 || n == 5)) ||
                    (model == DistortionModel::kEquidistant && n == 4);
  if (!ok_n) {
    return Status::Error(std::string("distortion model ") + DistortionModelName(model) + " takes " +
                         (model == DistortionModel::kRadtan        ? "4 or 5"
                          : model == DistortionModel::kEquidistant ? "4"
                                                                   : "0") +
                         " coefficients, got " + std::to_string(n));
  }
  for (double d : distortion) {
    if (!std::isfinite(d)) return Status::Error("distortion coefficients must be finite");
  }
  c.model_ = model;
  c.width_ = width;
  c.height_ = height;
  c.num_dist_ = static_cast<int>(n);
  for (int i = 0; i < 4; ++i) c.intr_[i] = intrinsics[i];
  for (size_t i = 0; i < n; ++i) c.dist_[i] = distortion[i];
  // Valid field of view: where the distortion curve is still increasing (one-to-one).
  if (model == DistortionModel::kEquidistant) {
    const double* k = c.dist_;
    c.max_angle_ = M_PI;
    for (double th = 1e-3; th < M_PI; th += 1e-3) {
      const double t2 = th * th;
      const double d = 1 + t2 * (3 * k[0] + t2 * (5 * k[1] + t2 * (7 * k[2] + t2 * 9 * k[3])));
      if (d <= 0) {
        c.max_angle_ = th - 1e-3;
        break;
      }
    }
  } else if (model == DistortionModel::kRadtan) {
    const double* k = c.dist_;
    c.max_angle_ = M_PI / 2;
    for (double r = 1e-3; r < 20; r += 1e-3) {
      const double r2 = r * r;
      const double d = 1 + r2 * (3 * k[0] + r2 * (5 * k[1] + r2 * 7 * k[4]));
      if (d <= 0) {
        c.max_radius_ = r - 1e-3;
        c.max_angle_ = std::atan(c.max_radius_);
        break;
      }
    }
  }
  c.cos_max_angle_ = std::cos(c.max_angle_);
  *out = std::move(c);
  return Status::Ok();
}

std::vector<double> CameraModel::DistortionCoefficients() const {
  return std::vector<double>(dist_, dist_ + num_dist_);
}

// d uv / d p by hand (the tag factors' hot path: ProjectPoint through a 3-wide Jet was ~14 %
// of test_13's Jacobian evaluations, its atan2 and the Jet arithmetic); the chain rule of
// ProjectPoint's formulas. false where ProjectPoint's own special cases apply (the optical
// axis of the equidistant model, a point behind a pinhole): the caller then uses the Jet.
bool CameraModel::AnalyticPointJacobian(const Eigen::Vector3d& p, Eigen::Vector2d* uv,
                                        Eigen::Matrix<double, 2, 3>* J) const {
  const double* k = dist_;
  const double fx = intr_[0], fy = intr_[1];
  double mx, my;
  Eigen::Matrix<double, 2, 3> Jm;  // d (mx, my) / d p
  if (model_ == DistortionModel::kEquidistant) {
    const double r2 = p.x() * p.x() + p.y() * p.y();
    if (r2 < 1e-20) return false;
    const double r = std::sqrt(r2), rho2 = r2 + p.z() * p.z();
    const double th = std::atan2(r, p.z()), t2 = th * th;
    const double thd = th * (1 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))));
    const double dthd = 1 + t2 * (3 * k[0] + t2 * (5 * k[1] + t2 * (7 * k[2] + t2 * 9 * k[3])));
    const double ux = p.x() / r, uy = p.y() / r;
    mx = thd * p.x() / r;  // as ProjectPoint rounds it
    my = thd * p.y() / r;
    // d th / d p = (z x / (r rho^2), z y / (r rho^2), -r / rho^2); d (x / r) / d (x, y) =
    // (y^2, -x y) / r^3, d (y / r) / d (x, y) = (-x y, x^2) / r^3.
    const Eigen::RowVector3d dth(p.z() * ux / rho2, p.z() * uy / rho2, -r / rho2);
    const double r3 = r2 * r;
    Jm.row(0) = dthd * ux * dth;
    Jm.row(1) = dthd * uy * dth;
    Jm(0, 0) += thd * p.y() * p.y() / r3;
    Jm(0, 1) -= thd * p.x() * p.y() / r3;
    Jm(1, 0) -= thd * p.x() * p.y() / r3;
    Jm(1, 1) += thd * p.x() * p.x() / r3;
  } else {
    if (!(p.z() > 1e-12)) return false;
    const double iz = 1 / p.z(), x = p.x() / p.z(), y = p.y() / p.z();  // as ProjectPoint
    Eigen::Matrix<double, 2, 3> Jxy;                                    // d (x, y) / d p
    Jxy << iz, 0, -x * iz, 0, iz, -y * iz;
    Eigen::Matrix2d Jd = Eigen::Matrix2d::Identity();  // d (mx, my) / d (x, y)
    if (model_ == DistortionModel::kRadtan) {
      const double r2 = x * x + y * y;
      const double radial = 1 + r2 * (k[0] + r2 * (k[1] + r2 * k[4]));
      const double dradial = k[0] + r2 * (2 * k[1] + r2 * 3 * k[4]);  // d radial / d r2
      mx = x * radial + 2 * k[2] * x * y + k[3] * (r2 + 2 * x * x);
      my = y * radial + k[2] * (r2 + 2 * y * y) + 2 * k[3] * x * y;
      Jd(0, 0) = radial + 2 * x * x * dradial + 2 * k[2] * y + 6 * k[3] * x;
      Jd(0, 1) = 2 * x * y * dradial + 2 * k[2] * x + 2 * k[3] * y;
      Jd(1, 0) = Jd(0, 1);
      Jd(1, 1) = radial + 2 * y * y * dradial + 6 * k[2] * y + 2 * k[3] * x;
    } else {
      mx = x;
      my = y;
    }
    Jm = Jd * Jxy;
  }
  (*uv)[0] = fx * mx + intr_[2];
  (*uv)[1] = fy * my + intr_[3];
  J->row(0) = fx * Jm.row(0);
  J->row(1) = fy * Jm.row(1);
  return true;
}

bool CameraModel::Project(const Eigen::Vector3d& p, Eigen::Vector2d* uv,
                          Eigen::Matrix<double, 2, 3>* J_uv_p, ParamJacobian* J_params) const {
  if (!p.allFinite()) return false;
  // The angle from the optical axis beyond max_angle_ (cos is decreasing on [0, pi]); an
  // atan2 here was ~5 % of a tag batch's Jacobian evaluations.
  if (p.z() < cos_max_angle_ * p.norm()) return false;
  if (!J_uv_p && !J_params) {
    return ProjectPoint(model_, intr_, dist_, p.data(), uv->data());
  }
  if (!J_params && AnalyticPointJacobian(p, uv, J_uv_p)) return true;
  if (!J_params) {
    // Only d uv / d p: a 3-wide Jet (the 12-wide one below was 8 % of a tag batch; the
    // first three derivative components are the same arithmetic either way).
    using Jet3 = ceres::Jet<double, 3>;
    Jet3 pj[3], ij[4], dj[5], out[2];
    for (int i = 0; i < 3; ++i) pj[i] = Jet3(p[i], i);
    for (int i = 0; i < 4; ++i) ij[i] = Jet3(intr_[i]);
    for (int i = 0; i < 5; ++i) dj[i] = Jet3(dist_[i]);
    if (!ProjectPoint(model_, ij, dj, pj, out)) return false;
    for (int r = 0; r < 2; ++r) {
      (*uv)[r] = out[r].a;
      (*J_uv_p).row(r) = out[r].v.transpose();
    }
    return true;
  }
  using Jet = ceres::Jet<double, 3 + kNumParams>;
  Jet pj[3], ij[4], dj[5], out[2];
  for (int i = 0; i < 3; ++i) pj[i] = Jet(p[i], i);
  for (int i = 0; i < 4; ++i) ij[i] = Jet(intr_[i], 3 + i);
  for (int i = 0; i < 5; ++i) dj[i] = Jet(dist_[i], 7 + i);
  if (!ProjectPoint(model_, ij, dj, pj, out)) return false;
  for (int r = 0; r < 2; ++r) {
    (*uv)[r] = out[r].a;
    if (J_uv_p) (*J_uv_p).row(r) = out[r].v.head<3>().transpose();
    if (J_params) (*J_params).row(r) = out[r].v.tail<kNumParams>().transpose();
  }
  return true;
}

bool CameraModel::Unproject(const Eigen::Vector2d& uv, Eigen::Vector3d* ray,
                            Eigen::Matrix<double, 3, 2>* J_ray_uv) const {
  if (!uv.allFinite()) return false;
  const double mx = (uv.x() - intr_[2]) / intr_[0];
  const double my = (uv.y() - intr_[3]) / intr_[1];
  Eigen::Vector3d r;
  if (model_ == DistortionModel::kEquidistant) {
    const double thd = std::hypot(mx, my);
    if (thd < 1e-300) {
      r = Eigen::Vector3d::UnitZ();
    } else {
      // theta_d(theta) increases on [0, max_angle]: beyond theta_d(max_angle) the pixel is
      // outside the valid field of view; inside, safeguarded Newton on the bracket (plain
      // Newton can jump past the fold of the polynomial onto its second branch).
      const double* k = dist_;
      auto f = [k](double th) {
        const double t2 = th * th;
        return th * (1 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))));
      };
      if (thd > f(max_angle_)) return false;
      double lo = 0, hi = max_angle_, th = std::min(thd, max_angle_);
      for (int it = 0; it < 100; ++it) {
        const double t2 = th * th;
        const double e = f(th) - thd;
        (e > 0 ? hi : lo) = th;
        const double df = 1 + t2 * (3 * k[0] + t2 * (5 * k[1] + t2 * (7 * k[2] + t2 * 9 * k[3])));
        double next = df > 0 ? th - e / df : 0.5 * (lo + hi);
        if (!(next >= lo && next <= hi)) next = 0.5 * (lo + hi);
        if (std::abs(next - th) < 1e-16 || hi - lo < 1e-16) {
          th = next;
          break;
        }
        th = next;
      }
      r = Eigen::Vector3d(std::sin(th) * mx / thd, std::sin(th) * my / thd, std::cos(th));
    }
  } else if (model_ == DistortionModel::kRadtan) {
    // Damped Newton on distort(x) = m with the autodiff Jacobian of the distortion. Past
    // the fold of the radial polynomial there is no valid solution: unconverged or
    // out-of-range results are reported as invalid rather than returned.
    const double unit_intr[4] = {1, 1, 0, 0};
    auto eval = [&](const Eigen::Vector2d& x, Eigen::Matrix2d* J) {
      using Jet = ceres::Jet<double, 2>;
      Jet p[3] = {Jet(x.x(), 0), Jet(x.y(), 1), Jet(1.0)};
      Jet ij[4], dj[5], o[2];
      for (int i = 0; i < 4; ++i) ij[i] = Jet(unit_intr[i]);
      for (int i = 0; i < 5; ++i) dj[i] = Jet(dist_[i]);
      ProjectPoint(model_, ij, dj, p, o);
      if (J) *J << o[0].v[0], o[0].v[1], o[1].v[0], o[1].v[1];
      return Eigen::Vector2d(o[0].a - mx, o[1].a - my);
    };
    Eigen::Vector2d x(mx, my);
    Eigen::Matrix2d J;
    Eigen::Vector2d e = eval(x, &J);
    for (int it = 0; it < 100 && e.norm() > 1e-15; ++it) {
      const Eigen::Vector2d step = J.partialPivLu().solve(e);
      double a = 1.0;
      Eigen::Vector2d xn = x - step, en = eval(xn, nullptr);
      while (!(en.norm() < e.norm()) && a > 1e-6) {
        a *= 0.5;
        xn = x - a * step;
        en = eval(xn, nullptr);
      }
      if (!(en.norm() < e.norm())) break;
      x = xn;
      e = eval(x, &J);
    }
    if (!x.allFinite() || e.norm() > 1e-12 || x.norm() > max_radius_) return false;
    r = Eigen::Vector3d(x.x(), x.y(), 1.0);
  } else {
    r = Eigen::Vector3d(mx, my, 1.0);
  }
  r.normalize();
  if (J_ray_uv) {
    // Implicit function: J_proj * J = I and r^T J = 0 (the ray stays unit).
    Eigen::Vector2d uv2;
    Eigen::Matrix<double, 2, 3> Jp;
    if (!Project(r, &uv2, &Jp)) return false;
    Eigen::Matrix3d A;
    A.topRows<2>() = Jp;
    A.row(2) = r.transpose();
    Eigen::Matrix<double, 3, 2> rhs = Eigen::Matrix<double, 3, 2>::Zero();
    rhs.topRows<2>() = Eigen::Matrix2d::Identity();
    *J_ray_uv = A.fullPivLu().solve(rhs);
  }
  *ray = r;
  return true;
}

Status CameraModel::Scaled(double f, CameraModel* out) const {
  if (!(f > 0)) return Status::Error("camera scale must be > 0");
  const int w = std::max(1, static_cast<int>(std::lround(width_ * f)));
  const int h = std::max(1, static_cast<int>(std::lround(height_ * f)));
  const double fx = static_cast<double>(w) / width_, fy = static_cast<double>(h) / height_;
  return Create(model_,
                Eigen::Vector4d(intr_[0] * fx, intr_[1] * fy, (intr_[2] + 0.5) * fx - 0.5,
                                (intr_[3] + 0.5) * fy - 0.5),
                DistortionCoefficients(), w, h, out);
}

bool CameraModel::InImage(const Eigen::Vector2d& uv, double border) const {
  // Pixel centres at integer coordinates: the image spans [-0.5, size - 0.5].
  return uv.x() >= -0.5 + border && uv.y() >= -0.5 + border && uv.x() <= width_ - 0.5 - border &&
         uv.y() <= height_ - 0.5 - border;
}

Status CameraModel::SetMask(int width, int height, std::vector<uint8_t> mask) {
  if (mask.empty()) {
    mask_.clear();
    return Status::Ok();
  }
  if (width != width_ || height != height_ || mask.size() != static_cast<size_t>(width) * height) {
    std::ostringstream os;
    os << "mask is " << width << "x" << height << " but the camera is " << width_ << "x" << height_;
    return Status::Error(os.str());
  }
  mask_ = std::move(mask);
  return Status::Ok();
}

bool CameraModel::IsUsable(const Eigen::Vector2d& uv) const {
  Eigen::Vector3d ray;
  return MaskAllows(uv) && Unproject(uv, &ray);
}

bool CameraModel::MaskAllows(const Eigen::Vector2d& uv) const {
  if (!InImage(uv)) return false;
  if (mask_.empty()) return true;
  const int x = std::clamp(static_cast<int>(std::lround(uv.x())), 0, width_ - 1);
  const int y = std::clamp(static_cast<int>(std::lround(uv.y())), 0, height_ - 1);
  return mask_[static_cast<size_t>(y) * width_ + x] > 127;
}

}  // namespace tunnelsam

// Watson tangent prior (thesis eq. 7.29): the knot tangent t should be a likely mode of the
// girdle Watson distribution W(mu, k) fitted to the scan's normals. The cost is
//   1/2 |r|^2 = gamma (-log W_m(t) + log W_m(mu)),  W_m of eq. 7.15 (watson::ModeLikelihood),
// which for a girdle (k < 0) is gamma (x - log I0(x)), x = |k| s / 2, s = 1 - (mu.t)^2, and
// for k > 0 gamma k s. Written as r = sqrt(2 gamma f(s) / s) (t x mu), smooth at t = +-mu
// (f(s) / s stays finite) and zero there.
#pragma once

#include <ceres/autodiff_cost_function.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

namespace tunnelsam {

class WatsonTangentPrior {
 public:
  WatsonTangentPrior(const Eigen::Vector3d& mu, double kappa, double gamma)
      : mu_(mu.normalized()), kappa_(kappa), gamma_(gamma) {}

  // f(s) / s for the girdle: (x - log I0(x)) / s with x = a s, a = |k| / 2. Power series of
  // I0 below x = 30 (60 terms), the asymptotic series of e^-x I0(x) above (error < 1e-7).
  template <typename T>
  static T GirdleCostOverS(const T& s, double a) {
    using std::log;
    using std::sqrt;
    const T x = T(a) * s;
    if (x < T(30)) {
      // log I0(x) = log(sum_k (x^2/4)^k / (k!)^2); (x - log I0) / s, with the small-s limit a.
      const T y = x * x / T(4);
      T term(1), sum(1);
      for (int k = 1; k < 60; ++k) {
        term = term * y / T(double(k) * k);
        sum = sum + term;
      }
      if (s < T(1e-12)) return T(a) - T(a * a) * s / T(4);  // x - x^2/4 + ... over s
      return (x - log(sum)) / s;
    }
    const T ix = T(1) / x;
    const T series = T(1) + ix * (T(1.0 / 8) + ix * (T(9.0 / 128) + ix * T(225.0 / 3072)));
    // x - log I0(x) = -log(e^-x I0(x)) = 0.5 log(2 pi x) - log(series)
    return (T(0.5) * log(T(2 * M_PI) * x) - log(series)) / s;
  }

  template <typename T>
  bool operator()(const T* knot, T* r) const {
    using Vec3 = Eigen::Matrix<T, 3, 1>;
    const Vec3 t = Vec3(knot[3], knot[4], knot[5]).normalized();
    const Vec3 cr = t.cross(mu_.cast<T>());
    const T s = cr.squaredNorm();  // 1 - (mu . t)^2
    const T f_over_s = kappa_ < 0 ? GirdleCostOverS(s, -0.5 * kappa_) : T(kappa_);
    using std::sqrt;
    const T scale = sqrt(T(2 * gamma_) * f_over_s);
    for (int k = 0; k < 3; ++k) r[k] = scale * cr[k];
    return true;
  }

  // Block: knot [r, t, rho] (KnotManifold); only t is used.
  static ceres::CostFunction* Create(const Eigen::Vector3d& mu, double kappa, double gamma) {
    return new ceres::AutoDiffCostFunction<WatsonTangentPrior, 3, 7>(
        new WatsonTangentPrior(mu, kappa, gamma));
  }

 private:
  Eigen::Vector3d mu_;
  double kappa_, gamma_;
};

}  // namespace tunnelsam

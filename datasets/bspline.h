// Uniform B-spline of any degree in R^D, evaluated with the basis-matrix form of Qin
// (2000), "General matrix representations for B-splines". Degree 5 gives a C^4 curve, so a
// flight built on it has continuous jerk, attitude and angular velocity: a simulated IMU is
// then exactly consistent with the trajectory.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <vector>

namespace tunnelsam {

template <int D>
class UniformBSpline {
 public:
  using Vec = Eigen::Matrix<double, D, 1>;

  // Control point i sits at time t0 + i * dt (the curve is valid on
  // [t0 + (k/2) dt, t0 + (n - 1 - k/2) dt] roughly; Evaluate clamps to the valid span).
  static constexpr int kMaxDegree = 9;

  // degree in [1, kMaxDegree].
  UniformBSpline(int degree, double t0, double dt, std::vector<Vec> control_points)
      : k_(std::clamp(degree, 1, kMaxDegree)), t0_(t0), dt_(dt), c_(std::move(control_points)) {
    M_ = BasisMatrix(k_);
  }

  int degree() const { return k_; }
  double t_min() const { return t0_ + 0.5 * k_ * dt_; }
  double t_max() const { return t0_ + (static_cast<double>(c_.size()) - 1 - 0.5 * k_) * dt_; }

  // Value and the first `order` time derivatives at t (out[0] = value).
  void Evaluate(double t, int order, Vec* out) const {
    // Segment j uses control points j .. j+k and spans times [t0 + (j + k/2) dt, +dt).
    const double x = (t - t0_) / dt_ - 0.5 * k_;
    const int nseg = static_cast<int>(c_.size()) - k_;
    int j = static_cast<int>(std::floor(x));
    j = std::max(0, std::min(nseg - 1, j));
    const double u = x - j;
    // Fixed-size scratch (degree <= kMaxDegree): this runs per IMU sample and per lidar
    // firing, so no heap allocation here.
    double pw[kMaxDegree + 1], w[kMaxDegree + 1];
    for (int d = 0; d <= order; ++d) {
      // d-th derivative of [1 u u^2 ... u^k] with respect to u.
      for (int i = 0; i <= k_; ++i) {
        double coef = 0;
        if (i >= d) {
          coef = 1;
          for (int m = 0; m < d; ++m) coef *= (i - m);
          coef *= std::pow(u, i - d);
        }
        pw[i] = coef;
      }
      for (int j = 0; j <= k_; ++j) {  // weights of the k+1 control points: M^T pw
        w[j] = 0;
        for (int i = 0; i <= k_; ++i) w[j] += M_(i, j) * pw[i];
      }
      Vec v = Vec::Zero();
      for (int i = 0; i <= k_; ++i) v += w[i] * c_[j + i];
      out[d] = v / std::pow(dt_, d);
    }
  }
  Vec operator()(double t) const {
    Vec v[1];
    Evaluate(t, 0, v);
    return v[0];
  }

  static Eigen::MatrixXd BasisMatrix(int k) {
    auto binom = [](int n, int r) {
      if (r < 0 || r > n) return 0.0;
      double b = 1;
      for (int i = 1; i <= r; ++i) b = b * (n - r + i) / i;
      return b;
    };
    double fact = 1;
    for (int i = 2; i <= k; ++i) fact *= i;
    Eigen::MatrixXd M(k + 1, k + 1);
    for (int i = 0; i <= k; ++i) {
      for (int j = 0; j <= k; ++j) {
        double s = 0;
        for (int l = j; l <= k; ++l) {
          s += ((l - j) % 2 ? -1.0 : 1.0) * binom(k + 1, l - j) * std::pow(k - l, k - i);
        }
        M(i, j) = binom(k, k - i) * s / fact;
      }
    }
    return M;
  }

 private:
  int k_;
  double t0_, dt_;
  std::vector<Vec> c_;
  Eigen::MatrixXd M_;
};

}  // namespace tunnelsam

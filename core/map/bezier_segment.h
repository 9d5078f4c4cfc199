// One spine segment between two knots as a cubic Bezier curve, templated on the scalar so
// that factors (ceres::Jet) and the map (double) use the same construction. See
// docs/MAP.md for the handle length.
#pragma once

#include <Eigen/Core>

namespace tunnelsam {

// Control points P0..P3 of the segment from knot (r_a, t_a) to knot (r_b, t_b):
// inner points on the tangents with handle h = 2 l / (3 (1 + t . c)), c the unit chord.
template <typename T>
void BezierControlPoints(const Eigen::Matrix<T, 3, 1>& r_a, const Eigen::Matrix<T, 3, 1>& t_a,
                         const Eigen::Matrix<T, 3, 1>& r_b, const Eigen::Matrix<T, 3, 1>& t_b,
                         Eigen::Matrix<T, 3, 1> P[4]) {
  const Eigen::Matrix<T, 3, 1> chord = r_b - r_a;
  const T l = chord.norm();
  const Eigen::Matrix<T, 3, 1> c = chord / l;
  const T h_a = T(2) * l / (T(3) * (T(1) + t_a.dot(c)));
  const T h_b = T(2) * l / (T(3) * (T(1) + t_b.dot(c)));
  P[0] = r_a;
  P[1] = r_a + h_a * t_a;
  P[2] = r_b - h_b * t_b;
  P[3] = r_b;
}

template <typename T, typename F>
Eigen::Matrix<T, 3, 1> BezierPoint(const Eigen::Matrix<T, 3, 1> P[4], const F& f) {
  const F g = F(1) - f;
  return (g * g * g) * P[0] + (F(3) * g * g * f) * P[1] + (F(3) * g * f * f) * P[2] +
         (f * f * f) * P[3];
}

// dB/df
template <typename T, typename F>
Eigen::Matrix<T, 3, 1> BezierDerivative(const Eigen::Matrix<T, 3, 1> P[4], const F& f) {
  const F g = F(1) - f;
  return (F(3) * g * g) * (P[1] - P[0]) + (F(6) * g * f) * (P[2] - P[1]) +
         (F(3) * f * f) * (P[3] - P[2]);
}

// d2B/df2
template <typename T, typename F>
Eigen::Matrix<T, 3, 1> BezierSecondDerivative(const Eigen::Matrix<T, 3, 1> P[4], const F& f) {
  return (F(6) * (F(1) - f)) * (P[2] - T(2) * P[1] + P[0]) +
         (F(6) * f) * (P[3] - T(2) * P[2] + P[1]);
}

// Radius, linear in the segment parameter.
template <typename T, typename F>
T SegmentRadius(const T& rho_a, const T& rho_b, const F& f) {
  return (F(1) - f) * rho_a + f * rho_b;
}

}  // namespace tunnelsam

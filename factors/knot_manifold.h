// A knot K = (r, t, rho) as one 7-double parameter block [rx ry rz tx ty tz rho] on
// R^3 x S^2 x R (tangent 6: dr, dt in the unit-vector chart, drho).
#pragma once

#include <ceres/manifold.h>
#include <ceres/product_manifold.h>

#include "core/geometry/manifolds.h"

namespace tunnelsam {

using KnotManifold = ceres::ProductManifold<ceres::EuclideanManifold<3>, UnitVectorManifold,
                                            ceres::EuclideanManifold<1>>;

// Value of a scalar or a ceres::Jet (for inner solves done in double inside a templated
// residual).
inline double ValueOf(double x) { return x; }
template <typename T>
double ValueOf(const T& x) {
  return x.a;
}

}  // namespace tunnelsam

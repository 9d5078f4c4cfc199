// Prior on a Euclidean block (a velocity, an IMU bias): r = diag(1/sigma) (x - x0). The
// estimator's start (velocity from the static initialisation, bias priors) and a
// featureless straight tube need it: there, axial velocity and the axial accelerometer bias
// are otherwise only determined up to the IMU's own double integration.
#pragma once

#include <ceres/sized_cost_function.h>

#include <Eigen/Core>

namespace tunnelsam {

template <int N>
class VectorPriorFactor final : public ceres::SizedCostFunction<N, N> {
 public:
  using Vec = Eigen::Matrix<double, N, 1>;
  VectorPriorFactor(const Vec& x0, const Vec& sigma) : x0_(x0), w_(sigma.cwiseInverse()) {}

  bool Evaluate(double const* const* x, double* residuals, double** jacobians) const override {
    const Eigen::Map<const Vec> v(x[0]);
    Eigen::Map<Vec> r(residuals);
    r = w_.cwiseProduct(v - x0_);
    if (jacobians && jacobians[0]) {
      Eigen::Map<Eigen::Matrix<double, N, N, Eigen::RowMajor>> J(jacobians[0]);
      J = w_.asDiagonal();
    }
    return true;
  }

 private:
  Vec x0_, w_;
};

}  // namespace tunnelsam

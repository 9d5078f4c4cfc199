// Builds a straight tunnel, queries it and uses a tunnelsam manifold in a Ceres problem.
#include <ceres/ceres.h>

#include <cstdio>

#include "core/geometry/manifolds.h"
#include "core/map/knot_chain.h"

struct Align {
  template <typename T>
  bool operator()(const T* v, T* r) const {
    r[0] = v[0] - T(0.6);
    r[1] = v[1] - T(0.8);
    r[2] = v[2];
    return true;
  }
};

int main() {
  tunnelsam::KnotChain chain;
  for (int i = 0; i < 5; ++i) {
    if (!chain.PushBack({Eigen::Vector3d(0.5 * i, 0, 0), Eigen::Vector3d::UnitX(), 1.5}).ok()) {
      return 1;
    }
  }
  const auto p = chain.ClosestPoint(Eigen::Vector3d(1.2, 0.3, 0));
  double v[3] = {1, 0, 0};
  ceres::Problem problem;
  problem.AddResidualBlock(new ceres::AutoDiffCostFunction<Align, 3, 3>(new Align), nullptr, v);
  problem.SetManifold(v, new tunnelsam::UnitVectorManifold);
  ceres::Solver::Options o;
  ceres::Solver::Summary s;
  ceres::Solve(o, &problem, &s);
  std::printf("s=%.6f distance=%.6f unit=(%.6f %.6f %.6f)\n", p.s, p.distance, v[0], v[1], v[2]);
  const bool ok = std::abs(p.s - 1.2) < 1e-9 && std::abs(p.distance - 0.3) < 1e-9 &&
                  std::abs(v[0] - 0.6) < 1e-6 && std::abs(v[1] - 0.8) < 1e-6;
  return ok ? 0 : 1;
}

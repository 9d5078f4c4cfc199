// Benchmarks of the map and camera primitives every frontend and the simulator call per
// point or per pixel: closest spine point (global and tracked), ray casting, projection.
#include <random>

#include "bench/bench_util.h"
#include "core/camera/camera_model.h"
#include "core/map/knot_chain.h"
#include "datasets/analytic_spine.h"

using namespace tunnelsam;

int main() {
  std::printf("tunnelsam map/camera benchmark on %s (one thread)\n",
              bench::MachineDescription().c_str());
  AnalyticSpine spine(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX());
  spine.AddStraight(40);
  spine.AddArc(M_PI / 6, 10, -Eigen::Vector3d::UnitY());
  spine.AddStraight(40);
  MapConfig cfg;
  KnotChain chain(cfg);
  if (!spine
           .ToKnotChain(
               cfg, [](double) { return 1.5; }, &chain)
           .ok())
    return 1;
  std::printf("map: %zu knots, %.1f m (center-hill-like)\n", chain.size(), chain.length());
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<Eigen::Vector3d> q, d;
  for (int i = 0; i < 4096; ++i) {
    q.push_back(chain.FromLocal(41 + 3 * u(rng), 0.8 * u(rng), 0.8 * u(rng)));
    d.push_back(Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized());
  }
  volatile double sink = 0;
  bench::Measure("ClosestPoint (global, whole chain)",
                 [&](int i) { sink = sink + chain.ClosestPoint(q[i & 4095]).s; });
  bench::Measure("ClosestParameterLocal (tracked from hint)", [&](int i) {
    sink = sink + chain.ClosestParameterLocal(q[i & 4095], chain.ParameterAtArcLength(41));
  });
  const double u0 = chain.ClosestPoint(q[0]).u;
  bench::Measure("IntersectRay (known origin parameter)", [&](int i) {
    const auto h = chain.IntersectRay(q[0], d[i & 4095], 30.0, u0);
    sink = sink + (h ? h->range : 0.0);
  });
  bench::Measure("ToLocal (s, y, z)", [&](int i) { sink = sink + chain.ToLocal(q[i & 4095]).y; });
  CameraModel cam;
  if (!CameraModel::Create(DistortionModel::kEquidistant, Eigen::Vector4d(470, 470, 640, 512),
                           {-0.013, -0.0099, 0.0121, -0.0045}, 1280, 1024, &cam)
           .ok()) {
    return 1;
  }
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 4096; ++i) pts.push_back(Eigen::Vector3d(u(rng), u(rng), 1.0 + 0.5 * u(rng)));
  bench::Measure("Equidistant Project", [&](int i) {
    Eigen::Vector2d uv;
    cam.Project(pts[i & 4095], &uv);
    sink = sink + uv.x();
  });
  bench::Measure("Equidistant Project + Jacobians", [&](int i) {
    Eigen::Vector2d uv;
    Eigen::Matrix<double, 2, 3> J;
    CameraModel::ParamJacobian Jp;
    cam.Project(pts[i & 4095], &uv, &J, &Jp);
    sink = sink + J(0, 0);
  });
  bench::Measure("Equidistant Unproject", [&](int i) {
    Eigen::Vector3d r;
    cam.Unproject(Eigen::Vector2d(300 + (i & 511), 200 + ((i >> 9) & 511)), &r);
    sink = sink + r.z();
  });
  return 0;
}

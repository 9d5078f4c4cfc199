// Lidar frontend stages on full simulated VLP-16 scans (0.2 deg, ~28 k points) of the
// center-hill penstock, by stage (target for the whole frontend: <= 10 ms median).
#include <algorithm>
#include <chrono>
#include <cstdlib>

#include "bench/bench_util.h"
#include "core/geometry/so3.h"
#include "datasets/lidar_simulator.h"
#include "datasets/simulator.h"
#include "frontends/lidar/knot_fitter.h"
#include "frontends/lidar/scan_preprocessor.h"

using namespace tunnelsam;

int main() {
  std::printf("tunnelsam lidar frontend benchmark on %s (one thread)\n",
              bench::MachineDescription().c_str());
  SceneConfig sc;
  Scene scene;
  if (!Scene::Build(sc, 1, &scene).ok()) return 1;
  std::unique_ptr<Trajectory> traj;
  FlightSummary sum;
  if (!PlanFlight(scene.spine(), 60, FlightConfig(), 1, &traj, &sum).ok()) return 1;
  Rig rig;
  if (!LoadRig(BuiltinRigDir("penstock-quad"), &rig).ok()) return 1;
  std::vector<LidarScan> scans;
  for (int i = 0; i < 20; ++i) {
    scans.push_back(
        SimulateLidarScan(scene, *traj, rig.lidar, LidarSimConfig(), 10.0 + 2.0 * i, 0, i));
  }
  std::vector<double> total, voxel, normals, deskew, watson, knots, labels, fit_total, frontend;
  std::vector<double> nknots, knot_cov, solves;
  size_t in = 0, out = 0;
  // Preprocesses one scan (constant 1.5 m/s de-skew) and returns the wall time [ms].
  auto preprocess = [&](const LidarScan& s, const LidarPreprocessConfig& cfg, ProcessedScan* p) {
    ScanMotion m;
    m.v_L = Eigen::Vector3d(1.5, 0, 0);
    const auto t0 = std::chrono::steady_clock::now();
    if (!PreprocessScan(s, rig.lidar, cfg, &m, p).ok()) std::exit(1);
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  };
  for (int rep = 0; rep < 5; ++rep) {
    for (const LidarScan& s : scans) {
      ProcessedScan p;
      const auto t0 = std::chrono::steady_clock::now();
      total.push_back(preprocess(s, LidarPreprocessConfig(), &p));
      const auto t1 = std::chrono::steady_clock::now();
      KnotFitResult r;
      if (!FitTunnelKnots(p, KnotFitConfig(), nullptr, &r).ok()) return 1;
      const auto t2 = std::chrono::steady_clock::now();
      fit_total.push_back(std::chrono::duration<double, std::milli>(t2 - t1).count());
      frontend.push_back(std::chrono::duration<double, std::milli>(t2 - t0).count());
      watson.push_back(r.stats.ms_watson);
      knots.push_back(r.stats.ms_knots);
      knot_cov.push_back(r.stats.ms_covariance);
      solves.push_back(r.stats.solves);
      labels.push_back(r.stats.ms_labels);
      nknots.push_back(static_cast<double>(r.knots.size()));
      deskew.push_back(p.stats.ms_deskew);
      voxel.push_back(p.stats.ms_voxel);
      normals.push_back(p.stats.ms_normals);
      in += p.stats.input;
      out += p.points.size();
    }
  }
  // The alternative normal estimator (normal_method: knn) on the same scans.
  std::vector<double> knn_pre, knn_normals;
  LidarPreprocessConfig knn_cfg;
  knn_cfg.normal_method = "knn";
  for (int rep = 0; rep < 5; ++rep) {
    for (const LidarScan& s : scans) {
      ProcessedScan p;
      knn_pre.push_back(preprocess(s, knn_cfg, &p));
      knn_normals.push_back(p.stats.ms_normals);
    }
  }
  auto report = [](const char* name, std::vector<double> v) {
    std::sort(v.begin(), v.end());
    std::printf("%-36s median %7.2f ms   p99 %7.2f ms\n", name, v[v.size() / 2],
                v[v.size() * 99 / 100]);
  };
  std::printf("%zu scans, mean %zu points in, %zu after voxel/normals\n", total.size(),
              in / total.size(), out / total.size());
  report("frontend total (preprocess + knots)", frontend);
  report("preprocess total", total);
  report("  de-skew + range trim", deskew);
  report("  voxel filters (fine + feature)", voxel);
  report("  normals + curvature (grid, default)", normals);
  report("knot fit total", fit_total);
  report("  watson (girdle fits)", watson);
  report("  knots (Ceres solves + covariances)", knots);
  report("    of which covariances", knot_cov);
  report("  point labels", labels);
  report("preprocess total, normal_method knn", knn_pre);
  report("  normals (kNN, k = 40)", knn_normals);
  std::sort(nknots.begin(), nknots.end());
  std::sort(solves.begin(), solves.end());
  std::printf("knots per scan: median %.0f; knot solves per scan: median %.0f\n",
              nknots[nknots.size() / 2], solves[solves.size() / 2]);
  return 0;
}

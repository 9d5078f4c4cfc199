// Lidar frontend stages on full simulated VLP-16 scans (0.2 deg, ~28 k points) of the
// center-hill penstock, by stage (target for the whole frontend: <= 10 ms median).
#include <algorithm>
#include <chrono>

#include "bench/bench_util.h"
#include "core/geometry/so3.h"
#include "datasets/lidar_simulator.h"
#include "datasets/simulator.h"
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
  std::vector<double> total, voxel, normals, deskew;
  size_t in = 0, out = 0;
  for (int rep = 0; rep < 5; ++rep) {
    for (const LidarScan& s : scans) {
      ProcessedScan p;
      ScanMotion m;
      m.v_L = Eigen::Vector3d(1.5, 0, 0);
      const auto t0 = std::chrono::steady_clock::now();
      if (!PreprocessScan(s, rig.lidar, LidarPreprocessConfig(), &m, &p).ok()) return 1;
      total.push_back(
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      deskew.push_back(p.stats.ms_deskew);
      voxel.push_back(p.stats.ms_voxel);
      normals.push_back(p.stats.ms_normals);
      in += p.stats.input;
      out += p.points.size();
    }
  }
  auto report = [](const char* name, std::vector<double> v) {
    std::sort(v.begin(), v.end());
    std::printf("%-36s median %7.2f ms   p99 %7.2f ms\n", name, v[v.size() / 2],
                v[v.size() * 99 / 100]);
  };
  std::printf("%zu scans, mean %zu points in, %zu after voxel/normals\n", total.size(),
              in / total.size(), out / total.size());
  report("preprocess total", total);
  report("  de-skew + range trim", deskew);
  report("  voxel filter (4 cm)", voxel);
  report("  normals + curvature (k = 40)", normals);
  return 0;
}

#include "datasets/simulator.h"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <future>
#include <random>

#include "core/io/map_io.h"
#include "core/io/tag_poses.h"

namespace tunnelsam {
namespace {

double Seconds(std::chrono::steady_clock::time_point a) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - a).count();
}

// Nearest-neighbour resampling of a mask to a camera resolution.
GrayImage ResizeMask(const GrayImage& m, int w, int h) {
  GrayImage out;
  out.width = w;
  out.height = h;
  out.data.resize(static_cast<size_t>(w) * h);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const int sx = std::min(m.width - 1, static_cast<int>((x + 0.5) * m.width / w));
      const int sy = std::min(m.height - 1, static_cast<int>((y + 0.5) * m.height / h));
      out.data[static_cast<size_t>(y) * w + x] = m.at(sx, sy) > 127 ? 255 : 0;
    }
  }
  return out;
}

}  // namespace

bool SimulationConfig::IsValid(std::string* why) const {
  if (!scene.IsValid(why) || !flight.IsValid(why) || !imu.IsValid(why) || !lidar.IsValid(why) ||
      !render.IsValid(why)) {
    return false;
  }
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (num_cameras < 0 || num_cameras > 16) return fail("sim: num_cameras in [0, 16]");
  if (!(camera_rate > 0 && camera_rate <= 200)) return fail("sim: camera_rate in (0, 200] Hz");
  if (!(camera_scale > 0.01 && camera_scale <= 2)) return fail("sim: camera_scale in (0.01, 2]");
  if (!(noise_scale >= 0)) return fail("sim: noise_scale >= 0");
  if (!(mist_per_minute >= 0 && mist_duration > 0 && mist_strength >= 0 && mist_strength <= 1)) {
    return fail("sim: mist_per_minute >= 0, mist_duration > 0, mist_strength in [0, 1]");
  }
  if (threads < 1 || threads > 64) return fail("sim: threads in [1, 64]");
  if (!(planar_step_deg >= 0.05 && planar_step_deg <= 5))
    return fail("sim: planar_step_deg in [0.05, 5]");
  return true;
}

Status LoadRig(const std::string& dir, Rig* rig) {
  Rig r;
  r.dir = dir;
  if (!std::filesystem::is_directory(dir))
    return Status::Error(dir + ": rig folder does not exist");
  TS_RETURN_IF_ERROR(ReadImuCalibration(dir + "/imu.yaml", &r.imu));
  std::vector<LidarCalibration> lidars;
  TS_RETURN_IF_ERROR(ReadLidarCalibrations(dir + "/lidar.yaml", &lidars));
  r.lidar = lidars[0];
  r.planar_lidars.assign(lidars.begin() + 1, lidars.end());
  TS_RETURN_IF_ERROR(ReadCameraChain(dir + "/camchain.yaml", &r.cameras));
  for (const CameraCalibration& c : r.cameras) {
    if (!c.T_cam_imu) return Status::Error(dir + "/camchain.yaml: " + c.name + " needs T_cam_imu");
    GrayImage m;
    if (!c.mask_path.empty()) {
      TS_RETURN_IF_ERROR(ReadGrayImage(c.mask_path, &m));
      if (m.width != c.model.width() || m.height != c.model.height()) {
        return Status::Error(c.mask_path + ": mask size differs from " + c.name + "'s resolution");
      }
    }
    r.masks.push_back(std::move(m));
  }
  *rig = std::move(r);
  return Status::Ok();
}

std::string BuiltinRigDir(const std::string& name) {
  for (const char* base : {TUNNELSAM_RIG_INSTALL_DIR, TUNNELSAM_RIG_SOURCE_DIR}) {
    const std::string d = std::string(base) + "/" + name;
    if (std::filesystem::is_directory(d)) return d;
  }
  return "";
}

double MistAt(const SimulationConfig& c, double duration, uint64_t seed, double t) {
  const int n = static_cast<int>(std::floor(duration / 60.0 * c.mist_per_minute + 0.5));
  std::mt19937_64 rng(seed ^ 0x6d697374ULL);
  std::uniform_real_distribution<double> start(std::min(5.0, duration),
                                               std::max(5.0, duration - 5.0 - c.mist_duration));
  double m = 0;
  for (int i = 0; i < n; ++i) {
    const double t0 = start(rng);
    const double x = (t - t0) / c.mist_duration;
    if (x > 0 && x < 1) m = std::max(m, c.mist_strength * std::pow(std::sin(M_PI * x), 2));
  }
  return m;
}

Status Simulate(const SimulationConfig& cfg_in, const Rig& rig, double duration, uint64_t seed,
                DatasetWriter* writer, const std::function<void(double)>& progress,
                SimulationReport* report) {
  std::string why;
  if (!cfg_in.IsValid(&why)) return Status::Error(why);
  SimulationConfig cfg = cfg_in;
  cfg.imu.noise_scale *= cfg.noise_scale;
  cfg.lidar.noise_scale *= cfg.noise_scale;
  cfg.render.noise_sigma *= cfg.noise_scale;
  cfg.render.seed = seed;
  SimulationReport rep;
  auto t_setup = std::chrono::steady_clock::now();

  Scene scene;
  TS_RETURN_IF_ERROR(Scene::Build(cfg.scene, seed, &scene));
  std::unique_ptr<Trajectory> traj;
  TS_RETURN_IF_ERROR(PlanFlight(scene.spine(), duration, cfg.flight, seed, &traj, &rep.flight));
  rep.knots = scene.spine().size();
  rep.tags = scene.tags().size();

  // Calibration and ground-truth map/tags.
  const int ncam = std::min<int>(cfg.num_cameras, rig.cameras.size());
  std::vector<CameraCalibration> cams;
  std::vector<CameraModel> models;
  for (int i = 0; i < ncam; ++i) {
    CameraCalibration c = rig.cameras[i];
    TS_RETURN_IF_ERROR(rig.cameras[i].model.Scaled(cfg.camera_scale, &c.model));
    if (!rig.masks[i].data.empty()) {
      const GrayImage m = ResizeMask(rig.masks[i], c.model.width(), c.model.height());
      TS_RETURN_IF_ERROR(c.model.SetMask(m.width, m.height, m.data));
      c.mask_path = writer->root() + "/calib/" + c.name + "_mask.png";
      TS_RETURN_IF_ERROR(WriteGrayImage(c.mask_path, m));
    } else {
      c.mask_path.clear();
    }
    models.push_back(c.model);
    cams.push_back(std::move(c));
  }
  if (cfg.imu_enabled) TS_RETURN_IF_ERROR(writer->WriteImuCalibration(rig.imu));
  const bool planar = cfg.planar_lidars && !rig.planar_lidars.empty();
  if (cfg.lidar_enabled || planar) {
    std::vector<LidarCalibration> lc = {rig.lidar};
    if (planar) lc.insert(lc.end(), rig.planar_lidars.begin(), rig.planar_lidars.end());
    TS_RETURN_IF_ERROR(writer->WriteLidarCalibrations(lc));
  }
  if (ncam > 0) TS_RETURN_IF_ERROR(writer->WriteCameraChain(cams));
  TS_RETURN_IF_ERROR(writer->WriteGroundTruthMap(MapFromChain(scene.spine())));
  if (!scene.tags().empty()) {
    std::vector<TagPose> tags;
    for (const SceneTag& t : scene.tags()) tags.push_back({t.id, t.size, t.T_W_tag});
    TS_RETURN_IF_ERROR(
        WriteTagPosesYaml(writer->root() + "/groundtruth/tags.yaml", "tunnel", tags));
  }
  rep.seconds_setup = Seconds(t_setup);

  const int64_t t0_ns = 1'000'000'000LL;  // flight time 0 = 1 s after the epoch
  // IMU and ground truth (ground truth at the IMU rate, EuRoC style).
  auto t_imu = std::chrono::steady_clock::now();
  TS_RETURN_IF_ERROR(SimulateImu(*traj, rig.imu, cfg.imu, seed ^ 0x696d75ULL, t0_ns,
                                 [&](const ImuSample& m, const GroundTruthState& g) -> Status {
                                   if (cfg.imu_enabled) TS_RETURN_IF_ERROR(writer->AddImu(m));
                                   ++rep.imu_samples;
                                   return writer->AddGroundTruth(g);
                                 }));
  rep.seconds_imu = Seconds(t_imu);

  // Lidar scans and camera frames in time order (stream -1 = cameras, k = lidar k).
  struct Stream {
    int lidar;
    double period;
    int count, next = 0;
  };
  std::vector<Stream> streams;
  auto count = [&](double period) {
    return static_cast<int>(std::floor((duration - period) / period + 1e-9)) + 1;
  };
  if (cfg.lidar_enabled) streams.push_back({0, 1.0 / rig.lidar.rate, count(1.0 / rig.lidar.rate)});
  if (planar) {
    for (size_t k = 0; k < rig.planar_lidars.size(); ++k) {
      const double p = 1.0 / rig.planar_lidars[k].rate;
      streams.push_back({static_cast<int>(k) + 1, p, count(p)});
    }
  }
  if (ncam > 0) {
    streams.push_back({-1, 1.0 / cfg.camera_rate,
                       static_cast<int>(std::floor(duration * cfg.camera_rate + 1e-9)) + 1});
  }
  LidarSimConfig planar_cfg = cfg.lidar;
  planar_cfg.azimuth_step_deg = cfg.planar_step_deg;
  while (true) {
    Stream* st_next = nullptr;
    for (Stream& st : streams) {
      if (st.next < st.count &&
          (!st_next || st.next * st.period < st_next->next * st_next->period)) {
        st_next = &st;
      }
    }
    if (!st_next) break;
    Stream& ev = *st_next;
    const double t_ev = ev.next * ev.period;
    const int64_t ns = t0_ns + std::llround(t_ev * 1e9);
    auto t = std::chrono::steady_clock::now();
    if (ev.lidar >= 0) {
      LidarScanStats st;
      const LidarCalibration& lcal = ev.lidar == 0 ? rig.lidar : rig.planar_lidars[ev.lidar - 1];
      const LidarScan scan = SimulateLidarScan(
          scene, *traj, lcal, ev.lidar == 0 ? cfg.lidar : planar_cfg, t_ev, ns,
          seed ^ (0x6c6964ULL + 7919ULL * ev.next + 104729ULL * ev.lidar), &st, cfg.threads);
      TS_RETURN_IF_ERROR(writer->AddLidarScan(scan, ev.lidar));
      if (ev.lidar == 0) {
        rep.points += scan.points.size();
        rep.lidar.fired += st.fired;
        rep.lidar.returned += st.returned;
        rep.lidar.dropped += st.dropped;
        rep.lidar.multipath += st.multipath;
        rep.lidar.no_hit += st.no_hit;
        ++rep.scans;
        rep.seconds_lidar += Seconds(t);
      } else {
        rep.planar_points += scan.points.size();
        ++rep.planar_scans;
        rep.seconds_planar += Seconds(t);
      }
    } else {
      const Pose T_W_B = traj->At(t_ev).T_W_B;
      const double mist = MistAt(cfg, duration, seed, t_ev);
      std::vector<GrayImage> imgs(ncam);
      auto render = [&](int c) {
        imgs[c] = RenderCameraImage(scene, models[c], T_W_B * cams[c].T_cam_imu->Inverse(),
                                    cfg.render, static_cast<uint64_t>(ev.next) * 16 + c, mist);
      };
      // Cameras in parallel, `threads` at a time; each image has its own seed, so the
      // result does not depend on the thread count.
      for (int c0 = 0; c0 < ncam; c0 += cfg.threads) {
        const int c1 = std::min(ncam, c0 + cfg.threads);
        std::vector<std::future<void>> jobs;
        for (int c = c0 + 1; c < c1; ++c) jobs.push_back(std::async(std::launch::async, render, c));
        render(c0);
        for (auto& j : jobs) j.get();
      }
      for (int c = 0; c < ncam; ++c) TS_RETURN_IF_ERROR(writer->AddImage(c, ns, imgs[c]));
      rep.images += ncam;
      rep.seconds_cameras += Seconds(t);
    }
    ++ev.next;
    if (progress) progress(t_ev / duration);
  }
  if (progress) progress(1.0);
  if (report) *report = rep;
  return writer->Close();
}

}  // namespace tunnelsam

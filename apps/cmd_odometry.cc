// `tunnelsam odometry <dataset> --out DIR [--realtime]` (the sliding window in sensor-time
// order) and `tunnelsam batch <dataset> --out DIR` (the window, then the full batch over
// all its keyframes and knots). Both write trajectory.tum (every keyframe: its final window
// estimate, or the batch's), trajectory_realtime.tum (each keyframe right after its own
// scan's solve, what a robot had), trajectory_local.csv (s, y, z, roll, pitch, yaw in the
// estimated map's frames A(s)/G(s) with sigmas), map.yaml, timing.csv, observability.csv,
// config.yaml (effective), summary.json and, when end walls (gates) were seen, walls.csv (the
// planes n . x = d in W); with --tag-map, once the map is registered,
// trajectory_map.tum (the trajectory in the map's frame). With camera images in the dataset and
// factors.tags enabled, the images are run through the AprilTag detector (config
// tag_detector) in time order and the tags become landmarks (config tunnel_tags): tags.yaml
// (the tag map, TagSLAM's poses.yaml form), tag_views.csv (detections per keyframe) and
// tag_keyframes.csv (keyframes per tag) are written too. Ctrl-C stops the run and writes everything
// computed so far.
#include <signal.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <thread>

#include "apps/app_util.h"
#include "apps/commands.h"
#include "apps/config_yaml.h"
#include "apps/runs.h"
#include "core/io/dataset.h"
#include "core/io/map_io.h"
#include "core/io/tag_poses.h"
#include "solvers/estimator.h"

namespace tunnelsam::app {
namespace {

// The only process-wide state: a signal handler can do nothing but set a flag.
std::atomic<bool> g_interrupted{false};
extern "C" void OnSigint(int) { g_interrupted = true; }

EstimatorConfig ToEstimatorConfig(const Config& c) {
  EstimatorConfig e;
  e.map = c.map;
  e.imu = c.imu;
  e.static_init = c.static_init;
  e.lidar = c.lidar;
  e.knots = c.knots;
  e.walls = c.end_walls;
  e.factors = c.factors;
  e.map_builder = c.map_builder;
  e.window = c.window;
  e.batch = c.batch;
  e.chain = c.chain;
  e.tags = c.tunnel_tags;
  e.tag_detector = c.tag_detector;
  return e;
}

struct RunStats {
  size_t scans = 0, keyframes = 0, skipped = 0, imu_errors = 0, not_circular = 0;
  size_t images = 0, image_errors = 0, detections = 0;
  std::vector<double> detect_ms;  // per image
  bool interrupted = false;
  double wall_s = 0;
};

// The camera images of a dataset merged in time order, fed to the estimator's tag detector.
class ImageFeeder {
 public:
  ImageFeeder(const Dataset& ds, Estimator* est) : ds_(ds), est_(est) {
    next_.assign(ds.cameras.size(), 0);
  }
  // Every image stamped at or before t.
  void FeedUntil(int64_t t, RunStats* stats) {
    while (true) {
      int cam = -1;
      for (size_t c = 0; c < next_.size(); ++c) {
        if (next_[c] >= ds_.camera_frames[c].size()) continue;
        const int64_t tc = ds_.camera_frames[c][next_[c]].t_ns;
        if (tc <= t && (cam < 0 || tc < ds_.camera_frames[cam][next_[cam]].t_ns)) {
          cam = static_cast<int>(c);
        }
      }
      if (cam < 0) return;
      const size_t i = next_[cam]++;
      GrayImage img;
      Status st = ds_.LoadCameraImage(cam, i, &img);
      const auto t0 = std::chrono::steady_clock::now();
      int n = 0;
      if (st.ok()) st = est_->AddImage(cam, ds_.camera_frames[cam][i].t_ns, img, &n);
      if (!st.ok()) {
        ++stats->image_errors;
        spdlog::warn("{}: {} (image skipped)", ds_.CameraImagePath(cam, i), st.message());
        continue;
      }
      ++stats->images;
      stats->detections += n;
      stats->detect_ms.push_back(
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    }
  }

 private:
  const Dataset& ds_;
  Estimator* est_;
  std::vector<size_t> next_;
};

// Feeds the dataset in sensor-time order (a scan when its sweep is complete).
Status RunWindow(const Dataset& ds, const OdometryOptions& o, Estimator* est,
                 std::vector<ScanReport>* reports, RunStats* stats, ImageFeeder* images) {
  const auto t0 = std::chrono::steady_clock::now();
  const int64_t sweep = static_cast<int64_t>(1e9 / std::max(1.0, ds.lidar_calibration->rate));
  const int64_t t_first = std::min(ds.imu.front().t_ns, ds.lidar_scans.front().t_ns);
  const int64_t t_stop = o.max_duration > 0 ? t_first + static_cast<int64_t>(o.max_duration * 1e9)
                                            : std::numeric_limits<int64_t>::max();
  size_t next_imu = 0;
  const size_t n = ds.lidar_scans.size();
  size_t last_progress = 0;
  auto feed_imu_until = [&](int64_t t) {
    while (next_imu < ds.imu.size() && ds.imu[next_imu].t_ns <= t) {
      if (Status st = est->AddImu(ds.imu[next_imu]); !st.ok()) {
        ++stats->imu_errors;
        spdlog::warn("{}/imu0/data.csv: {}", ds.root, st.message());
      }
      ++next_imu;
    }
  };
  for (size_t i = 0; i < n && !g_interrupted; ++i) {
    const int64_t t_scan = ds.lidar_scans[i].t_ns;
    if (t_scan > t_stop) break;
    if (o.realtime) {
      const auto due = t0 + std::chrono::nanoseconds(t_scan + sweep - t_first);
      std::this_thread::sleep_until(due);
    }
    feed_imu_until(t_scan + sweep);
    if (images) images->FeedUntil(t_scan + sweep, stats);
    LidarScan scan;
    ++stats->scans;
    if (Status st = ds.LoadLidarScan(i, &scan); !st.ok()) {
      spdlog::warn("{}: {} (scan skipped)", ds.LidarScanPath(i), st.message());
      ++stats->skipped;
      continue;
    }
    if (Status st = est->AddLidarScan(scan); !st.ok()) {
      spdlog::warn("{}: {}", ds.LidarScanPath(i), st.message());
      ++stats->skipped;
      continue;
    }
    feed_imu_until(t_scan + sweep + 1);  // the sample closing the sweep
    for (ScanReport& r : est->TakeReports()) {
      if (r.keyframe) {
        ++stats->keyframes;
      } else {
        ++stats->skipped;
        stats->not_circular += r.not_circular;
        spdlog::info("scan at {:.3f} s skipped: {}", r.t_ns * 1e-9, r.skipped);
      }
      reports->push_back(std::move(r));
    }
    if ((i + 1) * 20 / n != last_progress) {
      last_progress = (i + 1) * 20 / n;
      const auto latest = est->LatestState();
      spdlog::info("odometry {:3d}% ({}/{} scans, {} keyframes, {} map knots){}",
                   static_cast<int>(100 * (i + 1) / n), i + 1, n, stats->keyframes,
                   est->map().size(),
                   latest ? fmt::format(", at ({:.2f}, {:.2f}, {:.2f}) m", latest->T_W_B.p.x(),
                                        latest->T_W_B.p.y(), latest->T_W_B.p.z())
                          : std::string());
    }
  }
  if (!g_interrupted) feed_imu_until(t_stop);
  est->Flush();
  for (ScanReport& r : est->TakeReports()) reports->push_back(std::move(r));
  stats->interrupted = g_interrupted;
  stats->wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return Status::Ok();
}

// `batch_solution`: the estimator holds the batch's (sigmas from its covariances only; the
// window's observability belongs to the window's estimates).
Status WriteOutputs(const std::string& out, const Config& cfg, const Estimator& est,
                    const std::vector<ScanReport>& reports, const nlohmann::json& summary,
                    bool batch_solution) {
  const std::vector<KeyframeEstimate> kfs = est.Keyframes();
  std::vector<StampedPose> traj, rt;
  for (const KeyframeEstimate& k : kfs) {
    traj.push_back({k.t_ns * 1e-9, k.T_W_B});
    rt.push_back({k.t_ns * 1e-9, k.T_W_B_realtime});
  }
  TS_RETURN_IF_ERROR(WriteTum(out + "/trajectory.tum", traj));
  TS_RETURN_IF_ERROR(WriteTum(out + "/trajectory_realtime.tum", rt));
  if (const std::optional<Pose> T_W_M = est.TagMapRegistration()) {
    // With a registered tag map: the trajectory in the map's frame too (what a robot
    // localising against a surveyed map reports).
    const Pose T_M_W = T_W_M->Inverse();
    std::vector<StampedPose> in_map;
    for (const StampedPose& p : traj) in_map.push_back({p.t, T_M_W * p.T_W_B});
    TS_RETURN_IF_ERROR(WriteTum(out + "/trajectory_map.tum", in_map));
  }
  const KnotChain& map = est.map();
  if (map.size() >= 2) TS_RETURN_IF_ERROR(WriteMapYaml(out + "/map.yaml", MapFromChain(map)));
  {
    std::ofstream f(out + "/states.csv");
    f << "t_ns,vx,vy,vz,bax,bay,baz,bgx,bgy,bgz\n";
    for (const KeyframeEstimate& k : kfs) {
      f << k.t_ns << ',' << k.v_W.x() << ',' << k.v_W.y() << ',' << k.v_W.z() << ','
        << k.bias.acc.x() << ',' << k.bias.acc.y() << ',' << k.bias.acc.z() << ','
        << k.bias.gyro.x() << ',' << k.bias.gyro.y() << ',' << k.bias.gyro.z() << '\n';
    }
    if (!f) return Status::Error(out + "/states.csv: write failed");
  }
  {
    std::ofstream f(out + "/trajectory_local.csv");
    f << "t_ns,s,y,z,roll,pitch,yaw,sigma_axial,sigma_lateral,sigma_vertical,sigma_roll\n";
    std::map<int64_t, Observability> obs;
    for (const Observability& o : est.observability()) obs[o.t_ns] = o;
    for (const KeyframeEstimate& k : kfs) {
      if (map.size() < 2) break;
      Eigen::Matrix<double, 6, 1> l;
      if (k.local) {
        l = *k.local;
      } else {
        const LocalPosition lp = map.ToLocal(k.T_W_B.p);
        l << lp.s, lp.y, lp.z, map.LocalAttitude(lp.s, k.T_W_B.q.toRotationMatrix());
      }
      f << k.t_ns << ',' << l[0] << ',' << l[1] << ',' << l[2] << ',' << l[3] << ',' << l[4] << ','
        << l[5];
      double sa = NAN, sl = NAN, sv = NAN, sr = NAN;
      if (k.covariance) {  // batch: pose covariance in the body tangent, rotated to A(s)
        const Eigen::Matrix3d R = k.T_W_B.q.toRotationMatrix();
        const Eigen::Matrix3d A = map.FrameA(map.ParameterAtArcLength(l[0]));
        const Eigen::Matrix3d Sp = R * k.covariance->bottomRightCorner<3, 3>() * R.transpose();
        const Eigen::Matrix3d Sr = R * k.covariance->topLeftCorner<3, 3>() * R.transpose();
        sa = std::sqrt(A.col(0).dot(Sp * A.col(0)));
        sl = std::sqrt(A.col(1).dot(Sp * A.col(1)));
        sv = std::sqrt(A.col(2).dot(Sp * A.col(2)));
        sr = std::sqrt(A.col(0).dot(Sr * A.col(0)));
      } else if (auto it = obs.find(k.t_ns); !batch_solution && it != obs.end()) {
        sa = it->second.sigma_axial;
        sl = it->second.sigma_lateral;
        sv = it->second.sigma_vertical;
        sr = it->second.sigma_roll;
      }
      f << ',' << sa << ',' << sl << ',' << sv << ',' << sr << '\n';
    }
    if (!f) return Status::Error(out + "/trajectory_local.csv: write failed");
  }
  {
    std::ofstream f(out + "/timing.csv");
    f << "t_ns,keyframe,frontend_ms,solve_ms,marginalize_ms,total_ms,iterations,residuals,"
         "knots_fitted,map_knots,associate_ms,ceres_ms,observability_ms,still,tag_observations,"
         "tags_gated,wall_points,wall_id,wall_distance,fit_offset,skipped\n";
    // A keyframe the estimator dropped later (placed by the IMU alone before the estimate was
    // given up, "left its map"; a restart after a loss) is no keyframe of the outputs.
    std::set<int64_t> kept;
    for (const KeyframeEstimate& k : est.Keyframes()) kept.insert(k.t_ns);
    for (const ScanReport& r : reports) {
      const bool keyframe = r.keyframe && kept.count(r.t_ns) > 0;
      std::string why = r.skipped;
      if (r.keyframe && !keyframe) {
        why = "dropped later" + (est.lost().empty() ? std::string() : ": " + est.lost());
      }
      std::replace(why.begin(), why.end(), ',', ';');
      std::replace(why.begin(), why.end(), '"', '\'');
      f << r.t_ns << ',' << int(keyframe) << ',' << r.frontend_ms << ',' << r.solve_ms << ','
        << r.marginalize_ms << ',' << r.total_ms << ',' << r.iterations << ','
        << r.association.added << ',' << r.knots_fitted << ',' << r.map_knots << ','
        << r.associate_ms << ',' << r.ceres_ms << ',' << r.observability_ms << ',' << int(r.still)
        << ',' << r.tag_observations << ',' << r.tags_gated << ',' << r.wall_points << ','
        << r.wall_id << ',' << r.wall_distance << ',' << r.fit_offset << ",\"" << why << "\"\n";
    }
  }
  {
    std::ofstream f(out + "/observability.csv");
    f << "t_ns,s,info_axial,info_lateral,info_vertical,info_roll,sigma_axial,sigma_lateral,"
         "sigma_vertical,sigma_roll\n";
    for (const Observability& o : est.observability()) {
      f << o.t_ns << ',' << o.s << ',' << o.info_axial << ',' << o.info_lateral << ','
        << o.info_vertical << ',' << o.info_roll << ',' << o.sigma_axial << ',' << o.sigma_lateral
        << ',' << o.sigma_vertical << ',' << o.sigma_roll << '\n';
    }
  }
  if (const std::vector<Estimator::Wall> walls = est.Walls(); !walls.empty()) {
    std::ofstream f(out + "/walls.csv");
    f << "wall_id,nx,ny,nz,d,keyframes\n";
    for (const Estimator::Wall& w : walls) {
      f << w.id << ',' << w.n.x() << ',' << w.n.y() << ',' << w.n.z() << ',' << w.d << ','
        << w.keyframes << '\n';
    }
    if (!f) return Status::Error(out + "/walls.csv: write failed");
  }
  if (const std::vector<TagPose> tags = est.Tags(); !tags.empty()) {
    TS_RETURN_IF_ERROR(WriteTagPosesYaml(out + "/tags.yaml", "tunnel", tags));
    std::ofstream f(out + "/tag_views.csv");
    f << "t_ns,tag_observations\n";
    for (const KeyframeEstimate& k : kfs) f << k.t_ns << ',' << k.tag_observations << '\n';
    if (!f) return Status::Error(out + "/tag_views.csv: write failed");
    std::ofstream g(out + "/tag_keyframes.csv");
    g << "tag_id,keyframes\n";
    for (const auto& [id, n] : est.TagKeyframeCounts()) g << id << ',' << n << '\n';
    if (!g) return Status::Error(out + "/tag_keyframes.csv: write failed");
  }
  {
    std::ofstream f(out + "/config.yaml");
    f << ConfigToYaml(cfg);
  }
  {
    std::ofstream f(out + "/summary.json");
    f << summary.dump(2) << '\n';
  }
  return Status::Ok();
}

nlohmann::json Percentiles(std::vector<double> ms) {
  if (ms.empty()) return nullptr;
  std::sort(ms.begin(), ms.end());
  auto q = [&](double p) { return ms[std::min(ms.size() - 1, size_t(p * (ms.size() - 1) + 0.5))]; };
  return {{"p50_ms", q(0.5)},
          {"p90_ms", q(0.9)},
          {"p99_ms", q(0.99)},
          {"max_ms", ms.back()},
          {"n", ms.size()}};
}

nlohmann::json Latency(const std::vector<ScanReport>& reports) {
  std::vector<double> ms;
  for (const ScanReport& r : reports) {
    if (r.keyframe) ms.push_back(r.total_ms);
  }
  return Percentiles(ms);
}

// window.restart: when each estimate was given up, why, and when it was re-localised.
nlohmann::json Restarts(const Estimator& est) {
  nlohmann::json out = nlohmann::json::array();
  for (const Estimator::Restart& r : est.restarts()) {
    out.push_back(
        {{"lost_at_s", r.lost_t_ns * 1e-9},
         {"relocalised_at_s", r.relocalised_t_ns > 0 ? nlohmann::json(r.relocalised_t_ns * 1e-9)
                                                     : nlohmann::json(nullptr)},
         {"reason", r.reason}});
  }
  return out;
}

}  // namespace

int RunOdometry(const OdometryOptions& o, const Config& cfg, bool batch) {
  Dataset ds;
  if (Status st = OpenDataset(o.dataset, &ds); !st.ok()) {
    spdlog::error("{}", st.message());
    return 2;
  }
  if (!ds.has_imu() || !ds.imu_calibration || !ds.has_lidar() || !ds.lidar_calibration) {
    spdlog::error("{}: odometry needs imu0 and lidar0 with their calibrations", o.dataset);
    return 2;
  }
  std::error_code ec;
  std::filesystem::create_directories(o.out, ec);
  if (ec) {
    spdlog::error("{}: cannot create ({})", o.out, ec.message());
    return 2;
  }
  g_interrupted = false;
  // Ctrl-C stops this run; the previous handlers come back when it returns (the benchmark
  // runs more after it).
  struct SignalGuard {
    struct sigaction old_int {
    }, old_term{};
    SignalGuard() {
      struct sigaction sa {};
      sa.sa_handler = OnSigint;
      sigaction(SIGINT, &sa, &old_int);
      sigaction(SIGTERM, &sa, &old_term);
    }
    ~SignalGuard() {
      sigaction(SIGINT, &old_int, nullptr);
      sigaction(SIGTERM, &old_term, nullptr);
    }
  } signal_guard;
  Estimator est(ToEstimatorConfig(cfg), *ds.imu_calibration, *ds.lidar_calibration);
  std::unique_ptr<ImageFeeder> images;
  size_t n_images = 0;
  for (const auto& f : ds.camera_frames) n_images += f.size();
  if (n_images > 0 && cfg.factors.tags.enabled) {
    if (Status st = est.SetCameras(ds.cameras); !st.ok()) {
      spdlog::warn("{}: {}; running without tags", o.dataset, st.message());
    } else {
      images = std::make_unique<ImageFeeder>(ds, &est);
    }
  }
  if (!o.tag_map.empty()) {
    std::map<int, Pose> tag_map;
    Status st = ReadTagMapYaml(o.tag_map, &tag_map);
    if (st.ok() && tag_map.empty()) st = Status::Error(o.tag_map + ": no tag with a pose");
    if (st.ok()) st = est.SetTagMap(std::move(tag_map));
    if (!st.ok()) {
      spdlog::error("--tag-map: {}", st.message());
      return 2;
    }
    if (!images) spdlog::warn("--tag-map {}: no camera images (or tags off); not used", o.tag_map);
  }
  std::vector<ScanReport> reports;
  RunStats stats;
  spdlog::info("odometry on {} ({} scans, {} IMU samples{}) -> {}", o.dataset,
               ds.lidar_scans.size(), ds.imu.size(),
               images ? fmt::format(", {} images for tags", n_images) : std::string(), o.out);
  RunWindow(ds, o, &est, &reports, &stats, images.get());
  // The keyframes written: a lost estimate's last ones may have been dropped since.
  stats.keyframes = static_cast<int>(est.Keyframes().size());
  nlohmann::json summary = {{"dataset", o.dataset},
                            {"mode", batch ? "batch" : "window"},
                            {"scans", stats.scans},
                            {"keyframes", stats.keyframes},
                            {"skipped_scans", stats.skipped},
                            {"not_circular_scans", stats.not_circular},
                            {"imu_errors", stats.imu_errors},
                            {"imu_spikes", est.imu_spikes()},
                            {"map_knots", est.map().size()},
                            {"interrupted", stats.interrupted},
                            {"lost", est.lost()},  // why the estimate was given up, if so
                            {"restarts", Restarts(est)},
                            {"window_wall_s", stats.wall_s},
                            {"latency", Latency(reports)}};
  if (images) {
    int observations = 0;
    for (const ScanReport& r : reports) observations += r.tag_observations;
    if (!o.tag_map.empty()) {
      const std::optional<Pose> T_W_M = est.TagMapRegistration();
      summary["tag_map"] = {{"file", o.tag_map},
                            {"registered", T_W_M.has_value()},
                            {"registered_at_s", est.TagMapRegistrationTime() * 1e-9}};
      if (T_W_M) {
        summary["tag_map"]["T_W_M"] = {T_W_M->p.x(), T_W_M->p.y(), T_W_M->p.z(), T_W_M->q.x(),
                                       T_W_M->q.y(), T_W_M->q.z(), T_W_M->q.w()};
      } else {
        spdlog::warn("--tag-map {}: never registered (too few of its tags seen)", o.tag_map);
      }
    }
    summary["tags"] = {
        {"images", stats.images},           {"image_errors", stats.image_errors},
        {"detections", stats.detections},   {"observations_used", observations},
        {"tags_mapped", est.Tags().size()}, {"detect_ms", Percentiles(stats.detect_ms)}};
    spdlog::info(
        "tags: {} detections in {} images ({} used), {} tags mapped; detection p50 {:.1f} ms",
        stats.detections, stats.images, observations, est.Tags().size(),
        stats.detect_ms.empty() ? 0.0 : summary["tags"]["detect_ms"]["p50_ms"].get<double>());
  }
  if (stats.interrupted) spdlog::warn("interrupted: writing what was computed so far");
  bool batch_solved = false;
  if (batch && !stats.interrupted) {
    // The window's own trajectory first, beside the batch output.
    const std::string win = o.out + "/window";
    std::filesystem::create_directories(win, ec);
    if (Status st = WriteOutputs(win, cfg, est, reports, summary, false); !st.ok()) {
      spdlog::error("{}", st.message());
    }
    BatchReport br;
    if (Status st = est.SolveBatch(&br); !st.ok()) {
      spdlog::error("{} (the window's estimate is in {})", st.message(), win);
      summary["batch_error"] = st.message();
    } else {
      batch_solved = true;
      summary["batch"] = {{"keyframes", br.keyframes},
                          {"knots", br.knots},
                          {"residuals", br.residuals},
                          {"iterations", br.iterations},
                          {"cost_initial", br.cost_initial},
                          {"cost_final", br.cost_final},
                          {"wall_s", br.wall_s},
                          {"covariance_s", br.covariance_s},
                          {"termination", br.termination}};
      spdlog::info(
          "batch: {} keyframes, {} knots, {} residuals, {} iterations, {:.2f} s "
          "(covariances {:.2f} s)",
          br.keyframes, br.knots, br.residuals, br.iterations, br.wall_s, br.covariance_s);
    }
  }
  summary["peak_rss_mb"] = PeakRssMb();
  if (Status st = WriteOutputs(o.out, cfg, est, reports, summary, batch_solved); !st.ok()) {
    spdlog::error("{}", st.message());
    return 1;
  }
  const nlohmann::json lat = summary["latency"];
  spdlog::info(
      "{} keyframes of {} scans ({} skipped), {} map knots; latency p50 {} ms, p99 {} "
      "ms; peak memory {:.0f} MB; results in {}",
      stats.keyframes, stats.scans, stats.skipped, est.map().size(),
      lat.is_null() ? -1.0 : lat["p50_ms"].get<double>(),
      lat.is_null() ? -1.0 : lat["p99_ms"].get<double>(), PeakRssMb(), o.out);
  if (stats.keyframes == 0) {
    spdlog::error("no keyframe: the estimator never initialised (see the skipped scans)");
    return 1;
  }
  if (stats.not_circular > stats.scans / 10) {
    // What the estimator models (a generalized cylinder) is not what the scans show: the
    // outputs are written, but saying nothing would be a silent wrong answer.
    spdlog::error(
        "{}: {} of {} scans do not show a circular tube (window.min_knot_inlier_fraction): the "
        "cylinder model does not hold, the estimate in {} is not trustworthy",
        o.dataset, stats.not_circular, stats.scans, o.out);
    return 3;
  }
  return stats.interrupted ? 130 : 0;
}

void RegisterOdometry(CLI::App& app, GlobalOptions& g) {
  for (bool batch : {false, true}) {
    auto o = std::make_shared<OdometryOptions>();
    CLI::App* cmd =
        app.add_subcommand(batch ? "batch" : "odometry",
                           batch ? "the window, then the full batch over all keyframes and knots"
                                 : "sliding-window lidar-inertial odometry in sensor-time order");
    cmd->add_option("dataset", o->dataset, "dataset directory")->required();
    cmd->add_option("--out", o->out, "output directory")->required();
    cmd->add_option("--max-duration", o->max_duration, "process only the first S seconds");
    cmd->add_option("--tag-map", o->tag_map,
                    "a surveyed tag map (poses.yaml form) to localise against (config "
                    "tunnel_tags.map_*)");
    if (!batch) cmd->add_flag("--realtime", o->realtime, "pace the input at sensor time");
    cmd->callback([o, &g, batch] { g.exit_code = RunOdometry(*o, g.config, batch); });
  }
}

}  // namespace tunnelsam::app

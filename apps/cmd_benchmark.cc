// `tunnelsam benchmark <dataset> --out DIR`: the thesis's chapter-8 comparison on one flight.
//  1. lidar: the sliding window and the full batch (`tunnelsam batch`, tags off) in
//     DIR/lidar/window and DIR/lidar;
//  2. tags: every camera image through the AprilTag detector, then a TagSLAM-compatible
//     full batch (solvers/tag_slam; apps/benchmark.h says how it is set up) in DIR/tagslam;
//  3. comparison: gravity in the tag map from the level tag plane, the centreline from
//     opposite tag normals (core/map/tag_centreline), every estimate (window, batch, tags,
//     and ground truth when the dataset has it) in the local frames along that centreline
//     and along the batch's own map; differences to the tag estimate (the thesis's
//     reference) and, on simulated flights, errors against the truth; the tag-map metrics of
//     §8.2.1. Written: local_tag_centreline.csv, local_own_map.csv, centreline.csv,
//     tag_radii.csv, reprojection.csv, adjacent_tags.csv, tag_plane.csv, summary.json,
//     report.md and PNG plots (scripts/plot_benchmark.py).
// --reuse keeps DIR/lidar when it is complete (the tags and the comparison run again).
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>

#include "apps/app_util.h"
#include "apps/benchmark.h"
#include "apps/cmd_tagslam.h"
#include "apps/commands.h"
#include "apps/config_yaml.h"
#include "apps/evaluation.h"
#include "apps/runs.h"
#include "core/io/dataset.h"
#include "core/io/map_io.h"
#include "core/io/tag_poses.h"
#include "core/map/tag_centreline.h"

namespace tunnelsam::app {
namespace {

struct BenchmarkOptions {
  std::string dataset, out;
  double max_duration = 0;
  bool reuse = false, plots = true, realtime = false;
};

using Series = std::vector<StampedPose>;

nlohmann::json DiffJson(const LocalDifference& d) {
  return {{"n", d.n},
          {"lateral_rms_m", d.y_rms},
          {"vertical_rms_m", d.z_rms},
          {"lateral_mean_abs_m", d.y_mean_abs},
          {"vertical_mean_abs_m", d.z_mean_abs},
          {"roll_rms_deg", d.roll_rms},
          {"pitch_rms_deg", d.pitch_rms},
          {"yaw_rms_deg", d.yaw_rms}};
}

std::string DiffRow(const std::string& name, const LocalDifference& d) {
  return fmt::format("| {} | {} | {:.1f} ({:.1f}) | {:.1f} ({:.1f}) | {:.2f} | {:.2f} | {:.2f} |\n",
                     name, d.n, 100 * d.y_rms, 100 * d.y_mean_abs, 100 * d.z_rms,
                     100 * d.z_mean_abs, d.roll_rms, d.pitch_rms, d.yaw_rms);
}

Status WriteLocal(const std::string& path,
                  const std::vector<std::pair<std::string, std::vector<LocalEstimate>>>& all) {
  std::ofstream f(path);
  f << "estimator,t,s,y,z,roll_deg,pitch_deg,yaw_deg\n";
  const double deg = 180 / M_PI;
  for (const auto& [name, v] : all) {
    for (const LocalEstimate& e : v) {
      f << name << ',' << fmt::format("{:.6f}", e.t_ns * 1e-9) << ',' << e.s << ',' << e.y << ','
        << e.z << ',' << e.roll * deg << ',' << e.pitch * deg << ',' << e.yaw * deg << '\n';
    }
  }
  return f ? Status::Ok() : Status::Error(path + ": write failed");
}

// Every image of the flight (up to t_stop) through the detector, with progress.
Status DetectAll(const Dataset& ds, const TagDetectorConfig& dc, int64_t t_stop,
                 std::vector<ImageDetections>* out, int* errors, double* detect_s) {
  std::unique_ptr<TagDetector> det;
  TS_RETURN_IF_ERROR(TagDetector::Create(dc, &det));
  size_t total = 0, done = 0, last = 0;
  for (const auto& f : ds.camera_frames) total += f.size();
  const auto t0 = std::chrono::steady_clock::now();
  for (size_t c = 0; c < ds.cameras.size(); ++c) {
    for (size_t i = 0; i < ds.camera_frames[c].size(); ++i, ++done) {
      if (ds.camera_frames[c][i].t_ns > t_stop) continue;
      GrayImage img;
      ImageDetections im;
      im.cam = static_cast<int>(c);
      im.t_ns = ds.camera_frames[c][i].t_ns;
      Status st = ds.LoadCameraImage(c, i, &img);
      if (st.ok()) {
        GreyImageView v{img.width, img.height, img.width, img.data.data()};
        st = det->Detect(v, &im.detections);
      }
      if (!st.ok()) {
        ++*errors;
        spdlog::warn("{}: {} (image skipped)", ds.CameraImagePath(c, i), st.message());
        continue;
      }
      out->push_back(std::move(im));
      if (total && (done + 1) * 10 / total != last) {
        last = (done + 1) * 10 / total;
        spdlog::info("tag detection {:3d}% ({}/{} images)", int(100 * (done + 1) / total), done + 1,
                     total);
      }
    }
  }
  *detect_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return Status::Ok();
}

Status ReadMapChain(const std::string& path, const MapConfig& mc, KnotChain* chain) {
  MapFile mf;
  TS_RETURN_IF_ERROR(ReadMapYaml(path, &mf));
  return ChainFromMap(mf, mc, chain);
}

int RunBenchmark(const BenchmarkOptions& o, const Config& cfg) {
  namespace fs = std::filesystem;
  Dataset ds;
  if (Status st = OpenDataset(o.dataset, &ds); !st.ok()) {
    spdlog::error("benchmark: {}", st.message());
    return 2;
  }
  size_t n_images = 0;
  for (const auto& f : ds.camera_frames) n_images += f.size();
  if (n_images == 0) {
    spdlog::error("benchmark: {} has no camera images (the tag estimate needs them)", o.dataset);
    return 2;
  }
  std::error_code ec;
  fs::create_directories(o.out, ec);
  if (ec) {
    spdlog::error("benchmark: cannot create {}: {}", o.out, ec.message());
    return 2;
  }
  nlohmann::json j;
  j["dataset"] = fs::absolute(o.dataset).string();
  // 1. Lidar window and batch, tags off.
  const std::string lidar = o.out + "/lidar";
  const bool have_lidar =
      fs::exists(lidar + "/trajectory.tum") && fs::exists(lidar + "/window/trajectory.tum");
  if (o.reuse && have_lidar) {
    spdlog::info("benchmark: reusing {}", lidar);
  } else {
    Config lc = cfg;
    lc.factors.tags.enabled = false;
    OdometryOptions oo;
    oo.dataset = o.dataset;
    oo.out = lidar;
    oo.max_duration = o.max_duration;
    oo.realtime = o.realtime;
    spdlog::info("benchmark 1/3: lidar window and batch -> {}", lidar);
    const int rc = RunOdometry(oo, lc, true);
    if (rc == 130) {
      spdlog::warn("benchmark: interrupted; the lidar run's outputs are in {}", lidar);
      return 130;
    }
    if (rc != 0) {
      spdlog::error("benchmark: the lidar run failed ({}); comparing what exists", rc);
      j["lidar_error"] = rc;
    }
  }
  // 2. Tags.
  spdlog::info("benchmark 2/3: tag detection and tag SLAM -> {}/tagslam", o.out);
  const int64_t t_first = ds.imu.empty() ? 0 : ds.imu.front().t_ns;
  const int64_t t_stop = o.max_duration > 0 ? t_first + static_cast<int64_t>(o.max_duration * 1e9)
                                            : std::numeric_limits<int64_t>::max();
  std::vector<ImageDetections> images;
  int image_errors = 0;
  double detect_s = 0;
  TagSlamInputs in;
  std::unique_ptr<TagSlam> slam;
  TagSlamReport rep;
  int anchor = -1;
  const auto t_tags = std::chrono::steady_clock::now();
  Status st = DetectAll(ds, cfg.tag_detector, t_stop, &images, &image_errors, &detect_s);
  if (st.ok())
    st = MakeTagSlamInputs(ds.cameras, images, cfg.tunnel_tags.size, cfg.benchmark, &in, &anchor);
  if (st.ok()) st = TagSlam::Create(in, cfg.tagslam, &slam);
  if (st.ok()) st = slam->Run(&rep);
  if (!st.ok()) {
    spdlog::error("benchmark: tag estimate: {}", st.message());
    return 2;
  }
  const double tags_wall =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t_tags).count();
  fs::create_directories(o.out + "/tagslam", ec);
  if (Status w = WriteTagsOutputs(o.out + "/tagslam", in, *slam, rep, ConfigToYaml(cfg), tags_wall);
      !w.ok()) {
    spdlog::error("benchmark: {}", w.message());
    return 2;
  }
  size_t detections = 0;
  for (const ImageDetections& im : images) detections += im.detections.size();
  j["tags"] = {{"images", images.size()},
               {"image_errors", image_errors},
               {"detections", detections},
               {"accepted", rep.accepted},
               {"frames", rep.frames},
               {"anchor_tag", anchor},
               {"corner_rms_px", rep.corners.rms_px},
               {"detect_s", detect_s},
               {"wall_s", tags_wall},
               {"unconstrained", rep.unconstrained.size()}};
  spdlog::info("benchmark: {} detections in {} images, {} used; corner RMS {:.3f} px", detections,
               images.size(), rep.accepted, rep.corners.rms_px);

  // 3. Comparison. The tag map M: gravity from the level plane.
  spdlog::info("benchmark 3/3: comparison");
  const TagSlamSolution& sol = slam->solution();
  const Pose T_map_tunnel =
      sol.static_bodies.count("tunnel") ? sol.static_bodies.at("tunnel") : Pose();
  // Tags the solution pins down (marginal position sigma); without covariances all.
  const std::map<int, Vector6d>& sig = slam->sigmas().tags;
  if (sig.empty()) {
    spdlog::warn("benchmark: no tag covariances ({}); every tag is used", rep.covariance_status);
  }
  std::vector<double> sigmas;
  for (const auto& [id, s] : sig) sigmas.push_back(s.tail<3>().norm());
  std::sort(sigmas.begin(), sigmas.end());
  const double max_sigma = std::max(
      cfg.benchmark.max_tag_sigma,
      sigmas.empty() ? 0.0 : cfg.benchmark.max_tag_sigma_ratio * sigmas[sigmas.size() / 2]);
  std::map<int, Pose> tags_map;
  std::vector<int> weak;
  for (const auto& [id, T] : sol.tags) {
    auto it = sig.find(id);
    if (it != sig.end() && !(it->second.tail<3>().norm() <= max_sigma)) {
      weak.push_back(id);
      continue;
    }
    tags_map[id] = T_map_tunnel * T;
  }
  if (!weak.empty()) {
    std::string list;
    for (int id : weak) list += " " + std::to_string(id);
    spdlog::warn(
        "benchmark: {} tags with a position sigma above {:.3f} m are left out of the reference, "
        "with the frames that see only them:{}",
        weak.size(), max_sigma, list);
  }
  j["tags"]["weak_tags"] = weak;
  LevelPlane level;
  if (Status s = FitLevelPlane(tags_map, cfg.benchmark, &level); !s.ok()) {
    spdlog::error("benchmark: {} (no gravity in the tag map; the tag outputs are in {}/tagslam)",
                  s.message(), o.out);
    return 1;
  }
  const Pose T_M_map(Eigen::Quaterniond(level.R_up), Eigen::Vector3d::Zero());
  std::map<int, Pose> tags_M;
  for (const auto& [id, T] : tags_map) tags_M[id] = T_M_map * T;
  TagCentreline cl;
  if (Status s = FitTagCentreline(tags_M, cfg.tag_centreline, &cl); !s.ok()) {
    spdlog::error("benchmark: {} (the tag outputs are in {}/tagslam)", s.message(), o.out);
    return 1;
  }
  // The tag estimate: rig poses of the frames with accepted detections of pinned-down tags.
  std::set<int64_t> seen;
  for (const TagSlam::CornerRecord& r : slam->AcceptedDetections()) {
    if (tags_map.count(r.tag_id)) seen.insert(r.t_ns);
  }
  Series tag_traj;
  if (auto it = sol.dynamic_bodies.find("rig"); it != sol.dynamic_bodies.end()) {
    for (const auto& [t, T] : it->second) {
      if (seen.count(t)) tag_traj.push_back({t * 1e-9, T_M_map * T});
    }
  }
  Series window, batch, truth;
  if (Status s = ReadTum(lidar + "/window/trajectory.tum", &window); !s.ok()) {
    spdlog::warn("benchmark: {}", s.message());
  }
  if (Status s = ReadTum(lidar + "/trajectory.tum", &batch); !s.ok()) {
    spdlog::warn("benchmark: {}", s.message());
  }
  for (size_t i = 0; i < ds.groundtruth.size(); i += 10) {  // 20 Hz of the 200 Hz truth
    truth.push_back({ds.groundtruth[i].t_ns * 1e-9, ds.groundtruth[i].T_W_B});
  }
  struct Est {
    std::string name;
    Series poses;  // in its own frame
    Pose T_M;      // its frame -> M
    bool aligned = false;
  };
  std::vector<Est> est = {{"window", window, Pose(), false},
                          {"batch", batch, Pose(), false},
                          {"truth", truth, Pose(), false}};
  for (Est& e : est) {
    int matched = 0;
    e.aligned = AlignSeriesFourDof(e.poses, tag_traj, &e.T_M, &matched);
    if (!e.poses.empty() && !e.aligned) {
      spdlog::warn("benchmark: {}: only {} poses at tag frames; not compared", e.name, matched);
    }
  }
  // Local frames along the tag centreline.
  std::vector<std::pair<std::string, std::vector<LocalEstimate>>> on_tags = {
      {"tags", ProjectOntoMap(tag_traj, cl.chain)}};
  for (const Est& e : est) {
    if (e.aligned)
      on_tags.push_back({e.name, ProjectOntoMap(Transformed(e.T_M, e.poses), cl.chain)});
  }
  // Local frames along the lidar estimators' own maps: each lidar estimate on its own map,
  // the tag estimate and the truth on the batch's map.
  KnotChain batch_map, window_map;
  std::vector<std::pair<std::string, std::vector<LocalEstimate>>> on_own;
  const bool have_batch_map = ReadMapChain(lidar + "/map.yaml", cfg.map, &batch_map).ok();
  if (have_batch_map && est[1].aligned) {
    const Pose T_B_M = est[1].T_M.Inverse();
    on_own.push_back({"tags", ProjectOntoMap(Transformed(T_B_M, tag_traj), batch_map)});
    if (ReadMapChain(lidar + "/window/map.yaml", cfg.map, &window_map).ok()) {
      on_own.push_back({"window", ProjectOntoMap(window, window_map)});
    }
    on_own.push_back({"batch", ProjectOntoMap(batch, batch_map)});
    if (est[2].aligned) {
      on_own.push_back(
          {"truth", ProjectOntoMap(Transformed(T_B_M * est[2].T_M, truth), batch_map)});
    }
  }
  Status w = WriteLocal(o.out + "/local_tag_centreline.csv", on_tags);
  if (w.ok()) w = WriteLocal(o.out + "/local_own_map.csv", on_own);
  // Differences to the tag estimate and, with truth, errors against it.
  std::string md = "# Chapter-8 benchmark: " + o.dataset + "\n\n";
  auto diff_tables = [&](const char* key, const char* title,
                         const std::vector<std::pair<std::string, std::vector<LocalEstimate>>>& v) {
    if (v.empty()) return;
    const std::vector<LocalEstimate>* tags = nullptr;
    const std::vector<LocalEstimate>* gt = nullptr;
    for (const auto& [n, l] : v) {
      if (n == "tags") tags = &l;
      if (n == "truth") gt = &l;
    }
    md += std::string("## ") + title + "\n\n";
    const char* head =
        "| estimator | n | lateral RMS (mean abs) [cm] | vertical RMS (mean abs) [cm] | roll RMS "
        "[deg] | pitch RMS [deg] | yaw RMS [deg] |\n|---|---|---|---|---|---|---|\n";
    md += "Against the tag estimate (at its frames):\n\n";
    md += head;
    for (const auto& [n, l] : v) {
      if (n == "tags" || !tags) continue;
      const LocalDifference d = CompareLocal(l, *tags);
      j[key]["vs_tags"][n] = DiffJson(d);
      md += DiffRow(n, d);
    }
    if (gt) {
      md += "\nAgainst the ground truth (at each estimator's poses):\n\n";
      md += head;
      for (const auto& [n, l] : v) {
        if (n == "truth") continue;
        const LocalDifference d = CompareLocal(*gt, l);
        j[key]["vs_truth"][n] = DiffJson(d);
        md += DiffRow(n, d);
      }
    }
    md += "\n";
  };
  md += fmt::format(
      "Tag estimate: {} detections in {} images, {} accepted in {} frames, corner RMS {:.3f} px, "
      "anchor tag {}; {} tags mapped ({} more left out: position sigma above {:.3f} m), {} on the "
      "level plane; centreline from {} opposite pairs, {:.1f} m. Lidar: `{}`.\n\n",
      detections, images.size(), rep.accepted, seen.size(), rep.corners.rms_px, anchor,
      tags_M.size(), weak.size(), max_sigma, level.tags.size(), cl.control_points.size(),
      cl.chain.length(), lidar);
  diff_tables("tag_centreline", "Local frames along the tag centreline (thesis Fig. 8.13-8.16)",
              on_tags);
  diff_tables("own_map", "Local frames along the lidar estimators' own maps", on_own);
  // Against ground truth in the true tunnel frames (simulated flights).
  KnotChain true_map;
  const bool have_truth = !ds.groundtruth.empty() && ds.groundtruth_map &&
                          ChainFromMap(*ds.groundtruth_map, cfg.map, &true_map).ok();
  std::map<int, Pose> true_tags;
  if (fs::exists(ds.root + "/groundtruth/tags.yaml")) {
    if (Status s = ReadTagMapYaml(ds.root + "/groundtruth/tags.yaml", &true_tags); !s.ok()) {
      spdlog::warn("benchmark: {}", s.message());
    }
  }
  if (have_truth) {
    md +=
        "## Against the ground truth in the true tunnel frames A(s), G(s)\n\n"
        "| estimator | poses | lateral RMSE [cm] | vertical RMSE [cm] | axial RMSE [cm] | roll "
        "[deg] | pitch [deg] | yaw [deg] | ATE 4-DoF RMSE [cm] |\n"
        "|---|---|---|---|---|---|---|---|---|\n";
    for (const auto& [name, s] : {std::pair<std::string, const Series*>{"window", &window},
                                  {"batch", &batch},
                                  {"tags", &tag_traj}}) {
      TrajectoryEvaluation ev;
      if (s->empty() ||
          !EvaluateTrajectory(*s, ds.groundtruth, true_map, EvaluationConfig(), &ev).ok()) {
        continue;
      }
      j["vs_truth"][name] = {{"matched", ev.matched},
                             {"lateral_rmse_m", ev.y.rmse},
                             {"vertical_rmse_m", ev.z.rmse},
                             {"axial_rmse_m", ev.axial.rmse},
                             {"roll_rmse_deg", ev.roll_deg.rmse},
                             {"pitch_rmse_deg", ev.pitch_deg.rmse},
                             {"yaw_rmse_deg", ev.yaw_deg.rmse},
                             {"ate_4dof_rmse_m", ev.ate_4dof.rmse}};
      md += fmt::format(
          "| {} | {} | {:.1f} | {:.1f} | {:.1f} | {:.2f} | {:.2f} | {:.2f} | {:.1f} |\n", name,
          ev.matched, 100 * ev.y.rmse, 100 * ev.z.rmse, 100 * ev.axial.rmse, ev.roll_deg.rmse,
          ev.pitch_deg.rmse, ev.yaw_deg.rmse, 100 * ev.ate_4dof.rmse);
    }
    md += "\n";
  }
  // Tag-map quality (§8.2.1) and the centreline against the truth.
  const std::vector<FrameReprojection> reproj =
      ReprojectionPerFrame(in, *slam, cfg.tunnel_tags.size);
  const std::vector<AdjacentTags> adjacent =
      AdjacentLevelTags(tags_M, level.tags, cl.chain, true_tags);
  {
    std::ofstream f(o.out + "/reprojection.csv");
    f << "t,corners,mean,median,min,max,std\n";
    double sum = 0, sq = 0;
    int n = 0;
    for (const FrameReprojection& r : reproj) {
      f << fmt::format("{:.6f}", r.t_ns * 1e-9) << ',' << r.corners << ',' << r.mean << ','
        << r.median << ',' << r.min << ',' << r.max << ',' << r.stddev << '\n';
      sum += r.mean * r.corners;
      sq += (r.stddev * r.stddev + r.mean * r.mean) * r.corners;
      n += r.corners;
    }
    const double mean = n ? sum / n : NAN;
    j["map_quality"]["reprojection_mean_px"] = mean;
    j["map_quality"]["reprojection_std_px"] =
        n ? std::sqrt(std::max(0.0, sq / n - mean * mean)) : NAN;
    std::ofstream g(o.out + "/adjacent_tags.csv");
    g << "side,id1,id2,distance,true_distance\n";
    double dmin = 1e9, dmax = 0, dsum = 0, esum = 0, emax = 0;
    int ne = 0;
    for (const AdjacentTags& a : adjacent) {
      g << a.side << ',' << a.id1 << ',' << a.id2 << ',' << a.distance << ',' << a.true_distance
        << '\n';
      dmin = std::min(dmin, a.distance), dmax = std::max(dmax, a.distance), dsum += a.distance;
      if (std::isfinite(a.true_distance)) {
        const double e = std::abs(a.distance - a.true_distance);
        esum += e, emax = std::max(emax, e), ++ne;
      }
    }
    if (!adjacent.empty()) {
      j["map_quality"]["adjacent_distance_m"] = {
          {"n", adjacent.size()}, {"mean", dsum / adjacent.size()}, {"min", dmin}, {"max", dmax}};
      if (ne) j["map_quality"]["adjacent_distance_error_m"] = {{"mean", esum / ne}, {"max", emax}};
    }
    std::ofstream h(o.out + "/tag_plane.csv");
    h << "id,distance\n";
    double pm = 0, px = 0;
    for (const auto& [id, d] : level.distance) {
      h << id << ',' << d << '\n';
      pm += std::abs(d), px = std::max(px, std::abs(d));
    }
    j["map_quality"]["tag_to_plane_m"] = {{"n", level.distance.size()},
                                          {"mean", pm / std::max<size_t>(1, level.distance.size())},
                                          {"max", px}};
    md += "## Tag-map quality (thesis §8.2.1)\n\n";
    md += fmt::format("- corner reprojection error: mean {:.3f} px, std {:.3f} px over {} frames\n",
                      mean, j["map_quality"]["reprojection_std_px"].get<double>(), reproj.size());
    if (!adjacent.empty()) {
      md += fmt::format(
          "- adjacent level tags: {} pairs, distance mean {:.3f} m (min {:.3f}, max "
          "{:.3f})",
          adjacent.size(), dsum / adjacent.size(), dmin, dmax);
      md += ne ? fmt::format("; against the truth mean {:.1f} mm, max {:.1f} mm\n", 1e3 * esum / ne,
                             1e3 * emax)
               : "\n";
    }
    md += fmt::format(
        "- tag-to-plane distance of the {} level tags: mean {:.1f} mm, max {:.1f} mm\n",
        level.distance.size(), 1e3 * pm / std::max<size_t>(1, level.distance.size()), 1e3 * px);
  }
  // The centreline: control points, the sampled curve, tags, radii; with truth, its distance
  // from the true spine after aligning the tag map to the true tags.
  {
    std::ofstream f(o.out + "/centreline.csv");
    f << "kind,x,y,z,value\n";
    for (size_t i = 0; i < cl.control_points.size(); ++i) {
      const Eigen::Vector3d& p = cl.control_points[i];
      f << "control," << p.x() << ',' << p.y() << ',' << p.z() << ',' << cl.pair_gap[i] << '\n';
    }
    for (int id = cl.chain.front_id(); id <= cl.chain.back_id(); ++id) {
      const Knot& k = cl.chain.knot(id);
      f << "curve," << k.r.x() << ',' << k.r.y() << ',' << k.r.z() << ',' << k.rho << '\n';
    }
    for (const auto& [id, T] : tags_M) {
      f << "tag," << T.p.x() << ',' << T.p.y() << ',' << T.p.z() << ',' << id << '\n';
    }
    std::ofstream g(o.out + "/tag_radii.csv");
    g << "id,s,radius,fitted\n";
    for (const auto& tr : cl.tag_radii) {
      g << tr.id << ',' << tr.s << ',' << tr.radius << ',' << cl.RadiusAt(tr.s) << '\n';
    }
    std::vector<Eigen::Vector3d> a, b;
    for (const auto& [id, T] : tags_M) {
      if (auto it = true_tags.find(id); it != true_tags.end()) {
        a.push_back(T.p);
        b.push_back(it->second.p);
      }
    }
    if (have_truth && a.size() >= 3) {
      const Pose T_W_M = AlignSe3(a, b);
      std::vector<double> dist, drad, tag_err;
      for (size_t i = 0; i < a.size(); ++i) tag_err.push_back((T_W_M * a[i] - b[i]).norm());
      for (int id = cl.chain.front_id(); id <= cl.chain.back_id(); ++id) {
        const Knot& k = cl.chain.knot(id);
        const SpinePoint sp = true_map.ClosestPoint(T_W_M * k.r);
        if (sp.beyond_end) continue;
        dist.push_back(sp.distance);
        drad.push_back(k.rho - sp.radius);
      }
      const Pose T_M_W = T_W_M.Inverse();
      for (double s = true_map.s_front(); s <= true_map.s_back(); s += 0.5) {
        const Eigen::Vector3d p = T_M_W * true_map.AtArcLength(s).position;
        f << "truth," << p.x() << ',' << p.y() << ',' << p.z() << ','
          << true_map.AtArcLength(s).radius << '\n';
      }
      const Quantiles qd = Summarise(dist), qr = Summarise(drad), qt = Summarise(tag_err);
      j["centreline_vs_truth"] = {{"knots", qd.n},
                                  {"distance_rms_m", qd.rmse},
                                  {"distance_max_m", qd.max},
                                  {"radius_error_rms_m", qr.rmse},
                                  {"radius_error_max_m", qr.max},
                                  {"tag_position_error_rms_m", qt.rmse},
                                  {"tag_position_error_max_m", qt.max}};
      md += fmt::format(
          "- centreline ({:.1f} m, {} knots) against the true spine after aligning the tag map to "
          "the true tags (tag error RMS {:.1f} mm, max {:.1f} mm): distance RMS {:.1f} mm, max "
          "{:.1f} mm; radius error RMS {:.1f} mm, max {:.1f} mm\n",
          cl.chain.length(), qd.n, 1e3 * qt.rmse, 1e3 * qt.max, 1e3 * qd.rmse, 1e3 * qd.max,
          1e3 * qr.rmse, 1e3 * qr.max);
    }
  }
  j["centreline"] = {{"control_points", cl.control_points.size()},
                     {"length_m", cl.chain.length()},
                     {"level_tags", level.tags.size()}};
  j["peak_rss_mb"] = PeakRssMb();
  md +=
      "\nFigures: local_tag_centreline.png, local_own_map.png, map_quality.png, "
      "centreline.png.\n";
  std::ofstream(o.out + "/summary.json") << j.dump(2) << '\n';
  std::ofstream(o.out + "/report.md") << md;
  if (!w.ok()) {
    spdlog::error("benchmark: {}", w.message());
    return 1;
  }
  if (o.plots && !RunPlotScript("plot_benchmark.py", o.out)) {
    spdlog::warn("benchmark: no plots (see above)");
  }
  std::printf("%s", md.c_str());
  std::printf("benchmark: results in %s\n", o.out.c_str());
  return 0;
}

}  // namespace

void RegisterBenchmark(CLI::App& app, GlobalOptions& g) {
  auto o = std::make_shared<BenchmarkOptions>();
  CLI::App* cmd = app.add_subcommand(
      "benchmark",
      "the chapter-8 benchmark: lidar window and batch against the tag estimate of the same "
      "flight, in local frames along the tag centreline and the own map");
  cmd->add_option("dataset", o->dataset, "dataset directory (with camera images)")->required();
  cmd->add_option("--out", o->out, "output directory")->required();
  cmd->add_option("--max-duration", o->max_duration, "use only the first S seconds");
  cmd->add_flag("--reuse", o->reuse, "keep an existing DIR/lidar run");
  cmd->add_flag("--realtime", o->realtime, "pace the lidar run's window at sensor time");
  cmd->add_flag("!--no-plots", o->plots, "skip the PNG plots");
  cmd->callback([o, &g] { g.exit_code = RunBenchmark(*o, g.config); });
}

}  // namespace tunnelsam::app

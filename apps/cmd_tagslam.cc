// `tunnelsam tags <tagslam case> --out <dir>`: TagSLAM-compatible full-batch tag SLAM
// (solvers/tag_slam, config section `tagslam`): poses.yaml, camera_poses.yaml,
// trajectory_<body>.tum, solution.csv, tag_corners.txt, summary.json, config.yaml.
// `tunnelsam tags compare <dir> <reference.bag>`: our solution against TagSLAM's (rig
// trajectory, tags, extrinsics) and the corner residuals at both; compare.md/json, per
// dynamic body compare_<body>.csv and .png (trajectories and differences over time).
// Built into both binaries: `tunnelsam` (apps/main.cc, without PCL) and tunnelsam-full
// (apps/main_full.cc, with the whole configuration).
#include "apps/cmd_tagslam.h"

#include <spdlog/spdlog.h>

#include <Eigen/Cholesky>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "apps/app_util.h"
#include "core/geometry/so3.h"
#include "core/io/csv.h"
#include "core/io/tag_poses.h"

namespace tunnelsam::app {
namespace {

struct TagsOptions {
  std::string case_dir, out;
};
struct CompareOptions {
  std::string dir, reference, case_dir;
};

nlohmann::json CornerJson(const CornerStats& c) {
  return {{"detections", c.detections}, {"corners", c.corners},     {"missing", c.missing},
          {"rms_px", c.rms_px},         {"median_px", c.median_px}, {"p95_px", c.p95_px},
          {"max_px", c.max_px}};
}

int RunTags(const TagsOptions& o, const TagSlamConfig& cfg, const std::string& config_yaml) {
  const auto t0 = std::chrono::steady_clock::now();
  if (o.case_dir.empty() || o.out.empty()) {
    spdlog::error("tags: usage: tunnelsam tags <tagslam case dir> --out <dir>");
    return 2;
  }
  TagSlamInputs in;
  std::unique_ptr<TagSlam> slam;
  Status st = LoadTagslamCase(o.case_dir, &in);
  // Reading the case (bunzip2 of the detection bag, the bag read in a child process) apart
  // from the processing: TagSLAM's timings (docs/TAGSLAM.md) are of its processing.
  const double load_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (st.ok()) st = TagSlam::Create(in, cfg, &slam);
  if (!st.ok()) {
    spdlog::error("tags: {}", st.message());
    return 2;
  }
  std::error_code ec;
  std::filesystem::create_directories(o.out, ec);
  if (ec) {
    spdlog::error("tags: cannot create {}: {}", o.out, ec.message());
    return 2;
  }
  TagSlamReport rep;
  st = slam->Run(&rep);
  if (!st.ok()) {
    spdlog::error("tags: {}", st.message());
    return 2;
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (Status w = WriteTagsOutputs(o.out, in, *slam, rep, config_yaml, wall, load_s); !w.ok()) {
    spdlog::error("tags: {}", w.message());
    return 2;
  }
  std::string rej;
  for (const auto& [k, n] : rep.rejected) rej += " " + k + " " + std::to_string(n);
  std::printf(
      "tags: %d frames, %d detections, %d used (rejected:%s); %d variables; corner RMS %.3f px; "
      "wall %.2f s (reading the case %.2f s, final batch %.2f s, %d iterations%s); peak RSS %.0f "
      "MB\n",
      rep.frames, rep.detections, rep.accepted, rej.empty() ? " none" : rej.c_str(), rep.variables,
      rep.corners.rms_px, wall, load_s, rep.solve_s, rep.iterations,
      rep.converged ? "" : ", not converged", PeakRssMb());
  if (!rep.unconstrained.empty()) {
    std::printf("tags: %zu variables not constrained by their factors, e.g. %s\n",
                rep.unconstrained.size(), rep.unconstrained.front().c_str());
  }
  std::printf("tags: outputs in %s\n", o.out.c_str());
  return 0;
}

double AngleDeg(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  return so3::LogQuat(Eigen::Quaterniond(a.conjugate() * b)).norm() * 180.0 / M_PI;
}

int RunTagsCompare(const CompareOptions& o, const TagSlamConfig& cfg) {
  std::string case_dir = o.case_dir;
  if (case_dir.empty()) {
    std::ifstream f(o.dir + "/summary.json");
    if (!f) {
      spdlog::error("tags compare: {}/summary.json missing (give --case)", o.dir);
      return 2;
    }
    try {
      case_dir = nlohmann::json::parse(f).at("case").get<std::string>();
    } catch (const std::exception& e) {
      spdlog::error("tags compare: {}/summary.json: {}", o.dir, e.what());
      return 2;
    }
  }
  TagSlamInputs in;
  std::unique_ptr<TagSlam> slam;
  TagSlamSolution ours, ref;
  BagContents ref_bag;
  Status st = LoadTagslamCase(case_dir, &in);
  if (st.ok()) st = ReadTagSlamSolution(o.dir + "/solution.csv", &ours);
  if (st.ok()) st = ReadRosBag(o.reference, &ref_bag);
  if (st.ok()) st = SolutionFromReferenceBag(ref_bag, in, &ref);
  if (st.ok()) st = TagSlam::Create(in, cfg, &slam);
  TagSlamReport rep;
  // The accepted detections (for the residuals) come from the same initialisation and
  // solve as `tags` (deterministic), so both solutions are scored on the same factors.
  if (st.ok()) st = slam->Run(&rep);
  if (!st.ok()) {
    spdlog::error("tags compare: {}", st.message());
    return 2;
  }
  nlohmann::json j;
  std::string md = "# tags compare: " + o.dir + " vs " + o.reference + "\n\n";
  md +=
      "| body | frames (ours / TagSLAM / both) | mean position diff [cm] | max [cm] | mean "
      "rotation diff [deg] | max [deg] |\n|---|---|---|---|---|---|\n";
  // Pose differences over the keys both maps have (frames, tag ids, camera names).
  auto diffs = [&](const auto& a, const auto& b, nlohmann::json* out, const std::string& label) {
    int n = 0;
    double sp = 0, mp = 0, sr = 0, mr = 0;
    nlohmann::json missing = nlohmann::json::array();  // keys only TagSLAM has (the first 100)
    int n_missing = 0;
    for (const auto& [k, T] : b) {
      auto it = a.find(k);
      if (it == a.end()) {
        if (n_missing++ < 100) missing.push_back(k);
        continue;
      }
      ++n;
      const double dp = (it->second.p - T.p).norm(), dr = AngleDeg(it->second.q, T.q);
      sp += dp;
      sr += dr;
      mp = std::max(mp, dp);
      mr = std::max(mr, dr);
    }
    *out = {{"ours", a.size()},
            {"reference", b.size()},
            {"both", n},
            {"mean_position_diff_m", n ? sp / n : NAN},
            {"max_position_diff_m", mp},
            {"mean_rotation_diff_deg", n ? sr / n : NAN},
            {"max_rotation_diff_deg", mr},
            {"only_reference", n_missing},
            {"only_reference_first", missing}};
    char line[256];
    std::snprintf(line, sizeof line, "| %s | %zu / %zu / %d | %.3f | %.3f | %.4f | %.4f |\n",
                  label.c_str(), a.size(), b.size(), n, n ? 100 * sp / n : NAN, 100 * mp,
                  n ? sr / n : NAN, mr);
    md += line;
  };
  std::vector<std::string> plotted;
  // Frames seen in at least two detections: poses the data determine (a frame with one or
  // no detection hangs on the odometry, with 1 m fake odometry almost free).
  std::map<int64_t, int> seen;
  for (const TagSlam::CornerRecord& r : slam->AcceptedDetections()) ++seen[r.t_ns];
  for (const auto& [name, m] : ref.dynamic_bodies) {
    static const std::map<int64_t, Pose> kNone;
    const auto it = ours.dynamic_bodies.find(name);
    const auto& mine = it != ours.dynamic_bodies.end() ? it->second : kNone;
    diffs(mine, m, &j["bodies"][name], name);
    if (const int n = j["bodies"][name]["only_reference"].get<int>(); n > 0) {
      spdlog::warn(
          "tags compare: TagSLAM poses {} {} frames that we do not, the first at t = {} "
          "ns (compare.json bodies.{}.only_reference_first)",
          n, name, j["bodies"][name]["only_reference_first"][0].get<int64_t>(), name);
    }
    std::map<int64_t, Pose> ref_seen;
    for (const auto& [t, T] : m) {
      if (seen.count(t) && seen.at(t) >= 2) ref_seen[t] = T;
    }
    diffs(mine, ref_seen, &j["bodies_seen_twice"][name], name + " (frames with >= 2 detections)");
    // Per frame, for the plots: both positions and the differences.
    std::ofstream f(o.dir + "/compare_" + name + ".csv");
    f.precision(10);
    f << "t,x,y,z,x_ref,y_ref,z_ref,position_diff_m,rotation_diff_deg\n";
    for (const auto& [t, T] : m) {
      auto jt = mine.find(t);
      if (jt == mine.end()) continue;
      const Pose& A = jt->second;
      f << t * 1e-9 << ',' << A.p.x() << ',' << A.p.y() << ',' << A.p.z() << ',' << T.p.x() << ','
        << T.p.y() << ',' << T.p.z() << ',' << (A.p - T.p).norm() << ',' << AngleDeg(A.q, T.q)
        << '\n';
    }
    plotted.push_back(name);
    // The differences in units of TagSLAM's own marginal sigma (its odometry messages'
    // covariance, [rot, pos], GTSAM's tangent space: position in the body frame), along each
    // frame's difference: whether we differ by more than the data determine the pose.
    std::vector<double> z, sig;
    const std::string topic = "/tagslam/odom/body_" + name;
    for (const BagOdometry& od : ref_bag.odometry) {
      if (od.topic != topic) continue;
      const auto jt = mine.find(od.stamp_ns);
      const Eigen::Matrix3d S = od.pose_covariance.bottomRightCorner<3, 3>();
      if (jt == mine.end() || !(S.trace() > 0)) continue;
      const Eigen::Vector3d d = od.pose.q.inverse() * (jt->second.p - od.pose.p);
      sig.push_back(std::sqrt(S.trace() / 3));
      if (d.norm() < 1e-12) {
        z.push_back(0);
        continue;
      }
      const Eigen::Vector3d u = d.normalized();
      z.push_back(d.norm() / std::sqrt(std::max(u.dot(S * u), 1e-30)));
    }
    if (!z.empty()) {
      std::sort(z.begin(), z.end());
      std::sort(sig.begin(), sig.end());
      const auto q = [&](double f) { return z[std::min(z.size() - 1, size_t(f * z.size()))]; };
      const double sig_median = sig[sig.size() / 2];
      j["bodies_in_reference_sigmas"][name] = {{"frames", z.size()},
                                               {"median", q(0.5)},
                                               {"p95", q(0.95)},
                                               {"max", z.back()},
                                               {"reference_sigma_median_m", sig_median}};
      char line[320];
      std::snprintf(line, sizeof line,
                    "| %s: position diff / TagSLAM's own sigma along it (its sigma median %.2f "
                    "cm) | %zu frames | median %.3f | p95 %.3f | max %.3f | |\n",
                    name.c_str(), 100 * sig_median, z.size(), q(0.5), q(0.95), z.back());
      md += line;
    }
  }
  diffs(ours.tags, ref.tags, &j["tags"], "tags (T_body_tag)");
  diffs(ours.cameras, ref.cameras, &j["cameras"], "cameras (T_rig_cam)");
  diffs(ours.static_bodies, ref.static_bodies, &j["static_bodies"], "static bodies");
  const CornerStats at_ours = slam->EvaluateCorners(ours, false);
  const CornerStats at_ref = slam->EvaluateCorners(ref, true);
  TagSlamSolution ours_static = ours;
  ours_static.camera_frames.clear();
  const CornerStats at_ours_static = slam->EvaluateCorners(ours_static, false);
  const CornerStats at_ref_static = slam->EvaluateCorners(ref, false);
  j["corners"] = {{"ours", CornerJson(at_ours)},
                  {"reference", CornerJson(at_ref)},
                  {"ours_static_extrinsics", CornerJson(at_ours_static)},
                  {"reference_static_extrinsics", CornerJson(at_ref_static)}};
  md +=
      "\nCorner residuals of our accepted detections (per corner |duv|):\n\n| at | "
      "detections | missing | RMS [px] | median | p95 | max |\n|---|---|---|---|---|---|---|\n";
  auto crow = [&](const char* label, const CornerStats& c) {
    char line[256];
    std::snprintf(line, sizeof line, "| %s | %d | %d | %.4f | %.4f | %.4f | %.3f |\n", label,
                  c.detections, c.missing, c.rms_px, c.median_px, c.p95_px, c.max_px);
    md += line;
  };
  crow("ours", at_ours);
  crow("TagSLAM (per-frame cameras re-fitted if wiggle)", at_ref);
  crow("ours, static extrinsics", at_ours_static);
  crow("TagSLAM, static extrinsics", at_ref_static);
  // The whole graph's cost at both solutions: a lower corner RMS at TagSLAM's is only a
  // better optimum if the odometry, priors and measurements do not pay more for it.
  int kept = 0;
  const double cost_ours = slam->TotalCost(ours);
  const double cost_ref = slam->TotalCost(ref, &kept);
  j["total_cost"] = {{"ours", cost_ours}, {"reference", cost_ref}, {"reference_kept", kept}};
  char cost_line[256];
  std::snprintf(cost_line, sizeof cost_line,
                "\nTotal cost of our graph (corners, odometry, priors, measurements; Ceres' 0.5 "
                "sum of squares): at ours %.6g, at TagSLAM's %.6g (%d variables TagSLAM's "
                "solution lacks kept at ours)\n",
                cost_ours, cost_ref, kept);
  md += cost_line;
  // Our final batch started at TagSLAM's solution: if it ends at ours, TagSLAM's poses are
  // not a stationary point of this graph (its solver stopped short of the optimum) rather
  // than a second optimum of it.
  TagSlamSolution from_ref;
  double cost_from_ref = 0;
  int it_from_ref = 0;
  if (Status s2 = slam->SolveFrom(ref, &from_ref, &cost_from_ref, &it_from_ref); s2.ok()) {
    std::snprintf(cost_line, sizeof cost_line,
                  "\nOur final batch started at TagSLAM's solution: %d iterations, cost %.6g; "
                  "where it ends:\n\n",
                  it_from_ref, cost_from_ref);
    md += cost_line;
    md +=
        "| solution | poses (ours / TagSLAM / both) | mean position diff [cm] | max [cm] | mean "
        "rotation diff [deg] | max [deg] |\n|---|---|---|---|---|---|\n";
    j["from_reference"] = {{"iterations", it_from_ref}, {"cost", cost_from_ref}};
    static const std::map<int64_t, Pose> kNone;
    for (const auto& [name, m] : from_ref.dynamic_bodies) {
      const auto io = ours.dynamic_bodies.find(name);
      const auto ir = ref.dynamic_bodies.find(name);
      diffs(io != ours.dynamic_bodies.end() ? io->second : kNone, m,
            &j["from_reference"]["bodies_vs_ours"][name], name + ": ours vs from TagSLAM's");
      diffs(ir != ref.dynamic_bodies.end() ? ir->second : kNone, m,
            &j["from_reference"]["bodies_vs_reference"][name],
            name + ": TagSLAM's vs from TagSLAM's");
    }
    diffs(ours.tags, from_ref.tags, &j["from_reference"]["tags_vs_ours"],
          "tags: ours vs from TagSLAM's");
    diffs(ref.tags, from_ref.tags, &j["from_reference"]["tags_vs_reference"],
          "tags: TagSLAM's vs from TagSLAM's");
  } else {
    md += "\nOur final batch started at TagSLAM's solution: " + s2.message() + "\n";
  }
  if (!plotted.empty() && RunPlotScript("plot_tags_compare.py", o.dir)) {
    md += "\n";
    for (const std::string& b : plotted) md += "![" + b + "](compare_" + b + ".png)\n";
  }
  std::ofstream(o.dir + "/compare.json") << j.dump(2) << '\n';
  std::ofstream(o.dir + "/compare.md") << md;
  std::printf("%s", md.c_str());
  return 0;
}

}  // namespace

Status WriteTagsOutputs(const std::string& out, const TagSlamInputs& in, const TagSlam& slam,
                        const TagSlamReport& rep, const std::string& config_yaml, double wall_s,
                        double load_s) {
  const TagSlamSolution& s = slam.solution();
  const TagSlamSigmas& sig = slam.sigmas();
  TS_RETURN_IF_ERROR(WriteTagSlamSolution(out + "/solution.csv", s));
  // poses.yaml: static bodies with their poses, every body's tags.
  std::vector<BodyPoses> bodies;
  for (const TagslamBody& b : in.config.bodies) {
    BodyPoses bp;
    bp.name = b.name;
    bp.is_static = b.is_static;
    if (auto it = s.static_bodies.find(b.name); it != s.static_bodies.end()) {
      bp.pose = it->second;
      if (auto js = sig.static_bodies.find(b.name); js != sig.static_bodies.end()) {
        bp.rotation_sigma = js->second.head<3>();
        bp.position_sigma = js->second.tail<3>();
      }
    }
    bodies.push_back(bp);
  }
  std::map<std::string, size_t> body_of;
  for (size_t i = 0; i < bodies.size(); ++i) body_of[bodies[i].name] = i;
  std::map<int, std::pair<std::string, double>> tag_body;  // id -> body, size
  for (const TagslamBody& b : in.config.bodies) {
    for (const TagslamTag& t : b.tags)
      tag_body[t.id] = {b.name, t.size > 0 ? t.size : b.default_tag_size};
  }
  const TagslamBody* def = nullptr;
  for (const TagslamBody& b : in.config.bodies) {
    if (b.name == in.config.default_body) def = &b;
  }
  for (const auto& [id, T] : s.tags) {
    auto it = tag_body.find(id);
    std::string body = it != tag_body.end() ? it->second.first : (def ? def->name : "");
    if (body.empty()) continue;
    TagPose tp;
    tp.id = id;
    tp.size = it != tag_body.end() ? it->second.second : def->default_tag_size;
    tp.T_body_tag = T;
    if (auto js = sig.tags.find(id); js != sig.tags.end()) {
      tp.rotation_sigma = js->second.head<3>();
      tp.position_sigma = js->second.tail<3>();
    }
    bodies[body_of[body]].tags.push_back(tp);
  }
  TS_RETURN_IF_ERROR(WriteBodiesYaml(out + "/poses.yaml", bodies));
  // camera_poses.yaml: R = upper Cholesky factor of the marginal information.
  std::vector<TagslamCameraPose> cps;
  for (const TagslamCamera& c : in.cameras) {
    TagslamCameraPose cp;
    cp.camera = c.calibration.name;
    if (auto it = s.cameras.find(cp.camera); it != s.cameras.end()) {
      TagslamPose tp;
      tp.T = it->second;
      if (auto jt = sig.camera_covariances.find(cp.camera); jt != sig.camera_covariances.end()) {
        Eigen::LLT<Matrix6d> llt(jt->second.inverse());
        if (llt.info() == Eigen::Success) tp.sqrt_information = llt.matrixU();
      }
      cp.T_rig_cam = tp;
    }
    cps.push_back(cp);
  }
  TS_RETURN_IF_ERROR(WriteTagslamCameraPoses(out + "/camera_poses.yaml", cps));
  for (const auto& [name, m] : s.dynamic_bodies) {
    std::vector<StampedPose> tum;
    for (const auto& [t, T] : m) tum.push_back({t * 1e-9, T});
    TS_RETURN_IF_ERROR(WriteTum(out + "/trajectory_" + name + ".tum", tum));
  }
  std::vector<TagCornerRecord> rec;
  for (const TagSlam::CornerRecord& r : slam.AcceptedDetections()) {
    for (int k = 0; k < 4; ++k) rec.push_back({r.t_ns, r.tag_id, r.camera, k, r.uv[k]});
  }
  TS_RETURN_IF_ERROR(WriteTagCornersTxt(out + "/tag_corners.txt", rec));
  nlohmann::json j;
  j["case"] = std::filesystem::absolute(in.dir).string();
  j["frames"] = rep.frames;
  j["detections"] = rep.detections;
  j["accepted_detections"] = rep.accepted;
  j["rejected"] = rep.rejected;
  j["factors"] = {{"corner", rep.corner_factors},
                  {"prior", rep.prior_factors},
                  {"relative", rep.relative_factors},
                  {"measurement", rep.measurement_factors}};
  j["variables"] = rep.variables;
  j["iterations"] = rep.iterations;
  j["converged"] = rep.converged;
  j["cost"] = {{"initial", rep.initial_cost}, {"final", rep.final_cost}};
  j["time_s"] = {
      {"init", rep.init_s}, {"final_batch", rep.solve_s},    {"covariances", rep.covariance_s},
      {"load", load_s},     {"processing", wall_s - load_s}, {"wall", wall_s}};
  j["peak_rss_mb"] = PeakRssMb();
  j["unconstrained"] = rep.unconstrained;
  j["covariances"] = rep.covariance_status;
  j["corners"] = CornerJson(rep.corners);
  std::ofstream(out + "/summary.json") << j.dump(2) << '\n';
  std::ofstream(out + "/config.yaml") << config_yaml;
  return Status::Ok();
}

void RegisterTagSlam(CLI::App& app, const TagSlamConfig& cfg,
                     std::function<std::string()> config_yaml, int* exit_code) {
  auto t = std::make_shared<TagsOptions>();
  CLI::App* ts = app.add_subcommand(
      "tags", "TagSLAM-compatible full-batch tag SLAM on a TagSLAM case (config section tagslam)");
  ts->add_option("case", t->case_dir,
                 "folder with tagslam.yaml, cameras.yaml, camera_poses.yaml, tag_detections.bag");
  ts->add_option("--out", t->out, "output folder");
  ts->require_subcommand(0, 1);
  auto co = std::make_shared<CompareOptions>();
  CLI::App* cmp = ts->add_subcommand(
      "compare", "compare a `tags` result with TagSLAM's reference.bag (poses and residuals)");
  cmp->add_option("dir", co->dir, "output folder of `tunnelsam tags`")->required();
  cmp->add_option("reference", co->reference, "TagSLAM's reference.bag(.bz2)")->required();
  cmp->add_option("--case", co->case_dir, "the TagSLAM case (default: from summary.json)");
  cmp->callback([co, &cfg, exit_code] { *exit_code = RunTagsCompare(*co, cfg); });
  ts->callback([t, ts, &cfg, config_yaml, exit_code] {
    if (ts->get_subcommands().empty()) *exit_code = RunTags(*t, cfg, config_yaml());
  });
}

}  // namespace tunnelsam::app

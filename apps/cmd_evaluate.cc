// `tunnelsam evaluate <out> --gt <dataset>`: an estimator's output folder (trajectory.tum,
// optional map.yaml and timing.csv) against a dataset's ground truth; writes
// <out>/evaluation/{summary.json, errors.csv, report.md} and PNG plots
// (scripts/plot_evaluation.py, Debian's python3-matplotlib).
#include <fmt/ranges.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "apps/app_util.h"
#include "apps/commands.h"
#include "apps/evaluation.h"
#include "core/io/dataset.h"
#include "core/io/map_io.h"
#include "core/io/tag_poses.h"

namespace tunnelsam::app {
namespace {

struct EvaluateOptions {
  std::string out, gt;
  std::string align = "4dof";
  bool json = false, plots = true;
};

nlohmann::json QJson(const Quantiles& q) {
  return {{"rmse", q.rmse}, {"median", q.median}, {"p95", q.p95}, {"max", q.max}, {"n", q.n}};
}

// Named columns of a CSV with a header row, in one pass (estimator outputs: timing.csv's
// total_ms, trajectory_local.csv's t_ns ... sigma_axial). Columns listed in `nan_ok` may hold
// "nan" cells (kept as NaN); any other non-number is an error naming the file and row.
Status ReadCsvColumns(const std::string& path, const std::vector<std::string>& names,
                      const std::vector<std::string>& nan_ok,
                      std::vector<std::vector<double>>* out) {
  std::ifstream f(path);
  if (!f) return Status::Error(path + ": cannot open");
  std::string line;
  if (!std::getline(f, line)) return Status::Error(path + ": empty");
  std::vector<int> col(names.size(), -1);
  int k = 0, last = -1;
  std::stringstream hs(line);
  for (std::string c; std::getline(hs, c, ','); ++k) {
    for (size_t i = 0; i < names.size(); ++i) {
      if (c == names[i]) col[i] = k, last = std::max(last, k);
    }
  }
  for (size_t i = 0; i < names.size(); ++i) {
    if (col[i] < 0) return Status::Error(path + ": no " + names[i] + " column");
  }
  out->assign(names.size(), {});
  std::vector<std::string> cells;
  for (int row = 2; std::getline(f, line); ++row) {
    if (line.empty()) continue;
    cells.clear();
    std::stringstream ls(line);
    for (std::string c; static_cast<int>(cells.size()) <= last && std::getline(ls, c, ',');) {
      cells.push_back(c);
    }
    if (static_cast<int>(cells.size()) <= last) {
      return Status::Error(path + ":" + std::to_string(row) + ": fewer than " +
                           std::to_string(last + 1) + " columns");
    }
    for (size_t i = 0; i < names.size(); ++i) {
      const std::string& c = cells[col[i]];
      char* end = nullptr;
      const double v = std::strtod(c.c_str(), &end);
      const bool nan_allowed =
          std::find(nan_ok.begin(), nan_ok.end(), names[i]) != nan_ok.end() && std::isnan(v);
      if (end == c.c_str() || (!std::isfinite(v) && !nan_allowed)) {
        return Status::Error(path + ":" + std::to_string(row) + ": bad " + names[i] + " '" + c +
                             "'");
      }
      (*out)[i].push_back(v);
    }
  }
  return Status::Ok();
}

// Tags (when the output has them): the axial error over the keyframes that saw tags
// (tag_views.csv), after the tunnel alignment and against the own map, and the tag map
// (tags.yaml) against groundtruth/tags.yaml after the same alignment.
Status EvaluateTags(const EvaluateOptions& o, const Dataset& d, const TrajectoryEvaluation& ev,
                    const IntrinsicEvaluation& intrinsic, nlohmann::json* j) {
  const std::string views = o.out + "/tag_views.csv";
  if (std::filesystem::exists(views)) {
    std::vector<std::vector<double>> cols;
    TS_RETURN_IF_ERROR(ReadCsvColumns(views, {"t_ns", "tag_observations"}, {}, &cols));
    std::set<int64_t> seen;  // microseconds
    for (size_t i = 0; i < cols[0].size(); ++i) {
      if (cols[1][i] > 0) seen.insert(std::llround(cols[0][i] * 1e-3));
    }
    auto in_view = [&](double t_s) { return seen.count(std::llround(t_s * 1e6)) > 0; };
    std::vector<double> aligned, own;
    for (const PoseError& e : ev.errors) {
      if (in_view(e.t)) aligned.push_back(e.axial);
    }
    for (size_t i = 0; i < intrinsic.t.size(); ++i) {
      if (in_view(intrinsic.t[i])) own.push_back(intrinsic.axial_errors[i]);
    }
    (*j)["tags"]["keyframes_in_view"] = seen.size();
    (*j)["tags"]["axial_in_view_m"] = QJson(Summarise(aligned));
    if (intrinsic.valid) (*j)["tags"]["own_map_axial_in_view_m"] = QJson(Summarise(own));
  }
  const std::string tags_yaml = o.out + "/tags.yaml", gt_yaml = d.root + "/groundtruth/tags.yaml";
  if (std::filesystem::exists(tags_yaml) && std::filesystem::exists(gt_yaml)) {
    std::map<int, Pose> est, truth;
    TS_RETURN_IF_ERROR(ReadTagMapYaml(tags_yaml, &est));
    TS_RETURN_IF_ERROR(ReadTagMapYaml(gt_yaml, &truth));
    // Keyframes per tag (tag_keyframes.csv, when written): tags seen from several keyframes
    // are summarised apart too (a single view maps a tag with that view's error alone).
    std::map<int, int> views;
    const std::string counts = o.out + "/tag_keyframes.csv";
    if (std::filesystem::exists(counts)) {
      std::vector<std::vector<double>> cols;
      TS_RETURN_IF_ERROR(ReadCsvColumns(counts, {"tag_id", "keyframes"}, {}, &cols));
      for (size_t i = 0; i < cols[0].size(); ++i) {
        views[static_cast<int>(cols[0][i])] = static_cast<int>(cols[1][i]);
      }
    }
    std::vector<double> pos, rot, pos_multi, rot_multi;
    int unknown = 0;
    nlohmann::json per_tag = nlohmann::json::array();
    for (const auto& [id, T] : est) {
      auto it = truth.find(id);
      if (it == truth.end()) {
        ++unknown;
        continue;
      }
      const Pose Ta = ev.alignment * T;
      pos.push_back((Ta.p - it->second.p).norm());
      rot.push_back(Ta.q.angularDistance(it->second.q) * 180 / M_PI);
      per_tag.push_back({{"id", id},
                         {"keyframes", views.count(id) ? views[id] : -1},
                         {"position_error_m", pos.back()},
                         {"rotation_error_deg", rot.back()}});
      if (views.count(id) && views[id] >= 2) {
        pos_multi.push_back(pos.back());
        rot_multi.push_back(rot.back());
      }
    }
    if (!views.empty()) {
      (*j)["tags"]["multi_view_position_error_m"] = QJson(Summarise(pos_multi));
      (*j)["tags"]["multi_view_rotation_error_deg"] = QJson(Summarise(rot_multi));
    }
    (*j)["tags"]["per_tag"] = per_tag;
    (*j)["tags"]["mapped"] = est.size();
    (*j)["tags"]["not_in_truth"] = unknown;
    (*j)["tags"]["position_error_m"] = QJson(Summarise(pos));
    (*j)["tags"]["rotation_error_deg"] = QJson(Summarise(rot));
  }
  return Status::Ok();
}

// End walls (when the output has walls.csv): on every keyframe that measured one (timing.csv's
// wall_id), the estimated distance from the body to that wall against the true distance to
// the nearer end of the true tube (the simulator's gate closes the far end). Alignment-free:
// the axial position where the wall is in view. Walls measured by a single keyframe (a flat
// patch seen once: it tells the estimate nothing) are counted but not scored.
Status EvaluateWalls(const EvaluateOptions& o, const Dataset& d, const KnotChain& truth,
                     const std::vector<StampedPose>& est, nlohmann::json* j) {
  const std::string walls = o.out + "/walls.csv", timing = o.out + "/timing.csv";
  if (!std::filesystem::exists(walls) || !std::filesystem::exists(timing)) return Status::Ok();
  bool realtime = false;  // wall_distance: the real-time distance (outputs since 2026-12-20)
  {
    std::ifstream f(timing);
    std::string header;
    std::getline(f, header);
    if (header.find("wall_id") == std::string::npos) {
      spdlog::warn("{}: no wall_id column (an older output): end walls not scored", timing);
      return Status::Ok();
    }
    realtime = header.find(",wall_distance,") != std::string::npos;
  }
  std::vector<std::vector<double>> w, t;
  TS_RETURN_IF_ERROR(
      ReadCsvColumns(walls, {"wall_id", "nx", "ny", "nz", "d", "keyframes"}, {}, &w));
  if (realtime) {
    TS_RETURN_IF_ERROR(
        ReadCsvColumns(timing, {"t_ns", "wall_id", "wall_distance"}, {"wall_distance"}, &t));
  } else {
    TS_RETURN_IF_ERROR(ReadCsvColumns(timing, {"t_ns", "wall_id"}, {}, &t));
  }
  std::map<int, size_t> row;  // wall id -> walls.csv row
  for (size_t k = 0; k < w[0].size(); ++k) row[static_cast<int>(w[0][k])] = k;
  std::map<int64_t, Pose> at;  // estimate by time [us]
  for (const StampedPose& p : est) at[std::llround(p.t * 1e6)] = p.T_W_B;
  const Knot ends[2] = {truth.knot(truth.front_id()), truth.knot(truth.back_id())};
  std::vector<double> err, err_rt;
  std::set<int> scored;
  for (size_t i = 0; i < t[0].size(); ++i) {
    auto r = row.find(static_cast<int>(t[1][i]));
    if (r == row.end() || w[5][r->second] < 2) continue;
    const int64_t t_ns = std::llround(t[0][i]);
    auto it = at.find(std::llround(t_ns * 1e-3));
    Pose T_true;
    if (it == at.end() || !InterpolateGroundTruth(d.groundtruth, t_ns, &T_true)) continue;
    const size_t k = r->second;
    const Eigen::Vector3d n = Eigen::Vector3d(w[1][k], w[2][k], w[3][k]).normalized();
    const double est_dist = n.dot(it->second.p) - w[4][k];
    double true_dist = 1e300;
    for (int e = 0; e < 2; ++e) {  // into the tube: +t at the front end, -t at the back end
      const double dist = (e == 0 ? 1.0 : -1.0) * ends[e].t.dot(T_true.p - ends[e].r);
      if (std::abs(dist) < std::abs(true_dist)) true_dist = dist;
    }
    err.push_back(est_dist - true_dist);
    if (realtime && std::isfinite(t[2][i])) err_rt.push_back(t[2][i] - true_dist);
    scored.insert(r->first);
  }
  (*j)["walls"] = {{"walls", w[0].size()},
                   {"walls_scored", scored.size()},
                   {"keyframes_with_wall", err.size()},
                   {"distance_error_m", QJson(Summarise(err))}};
  if (!err_rt.empty()) (*j)["walls"]["realtime_distance_error_m"] = QJson(Summarise(err_rt));
  return Status::Ok();
}

int RunEvaluate(const EvaluateOptions& o, const Config& cfg) {
  EvaluationConfig ec;
  if (Status st = ParseAlignment(o.align, &ec.tunnel_alignment); !st.ok()) {
    return spdlog::error("{}", st.message()), 2;
  }
  std::vector<StampedPose> est;
  const std::string tum = o.out + "/trajectory.tum";
  if (Status st = ReadTum(tum, &est); !st.ok()) return spdlog::error("{}", st.message()), 2;
  Dataset d;
  if (Status st = OpenDataset(o.gt, &d); !st.ok()) return spdlog::error("{}", st.message()), 2;
  if (d.groundtruth.empty() || !d.groundtruth_map) {
    spdlog::error("{}: needs ground-truth states and groundtruth/map.yaml", o.gt);
    return 2;
  }
  KnotChain truth(cfg.map);
  if (Status st = ChainFromMap(*d.groundtruth_map, cfg.map, &truth); !st.ok()) {
    return spdlog::error("{}: ground-truth map: {}", o.gt, st.message()), 2;
  }
  TrajectoryEvaluation ev;
  if (Status st = EvaluateTrajectory(est, d.groundtruth, truth, ec, &ev); !st.ok()) {
    return spdlog::error("{}: {}", tum, st.message()), 2;
  }
  if (ev.unmatched) spdlog::warn("{}: {} poses outside the ground truth's span", tum, ev.unmatched);
  nlohmann::json j;
  j["estimate"] = o.out;
  j["ground_truth"] = o.gt;
  j["poses"] = {{"matched", ev.matched}, {"unmatched", ev.unmatched}};
  j["distance_m"] = ev.distance;
  j["ate_se3_m"] = QJson(ev.ate_se3);
  j["ate_4dof_m"] = QJson(ev.ate_4dof);
  for (const RpeStat& r : ev.rpe) {
    j["rpe"][fmt::format("{:g}m", r.segment)] = {{"translation_m", QJson(r.translation)},
                                                 {"rotation_deg", QJson(r.rotation_deg)}};
  }
  j["tunnel_alignment"] = o.align;
  j["axial_m"] = QJson(ev.axial);
  j["axial_drift_pct"] = ev.axial_drift_pct;
  j["max_axial_drift_pct_beyond_5m"] = ev.max_axial_drift_pct;
  j["cross_section_y_m"] = QJson(ev.y);
  j["cross_section_z_m"] = QJson(ev.z);
  j["roll_deg"] = QJson(ev.roll_deg);
  j["pitch_deg"] = QJson(ev.pitch_deg);
  j["yaw_deg"] = QJson(ev.yaw_deg);
  const std::string map_path = o.out + "/map.yaml";
  IntrinsicEvaluation intrinsic;
  AxialConsistency axial;
  std::vector<MapEvaluation::KnotError> knot_errors;
  if (std::filesystem::exists(map_path)) {
    MapFile mf;
    if (Status st = ReadMapYaml(map_path, &mf); !st.ok()) {
      return spdlog::error("{}", st.message()), 2;
    }
    std::vector<Knot> knots;
    std::vector<double> knot_s;
    for (const MapKnotRecord& k : mf.knots) {
      knots.push_back(k.knot);
      knot_s.push_back(k.s);
    }
    const MapEvaluation me = EvaluateMap(knots, knot_s, ev.alignment, truth);
    knot_errors = me.per_knot;
    // Against the estimate's own tunnel frame (alignment-free): trajectory_local.csv when
    // written (the window's is in the map as it was at each pose), else the poses projected
    // onto map.yaml.
    std::vector<LocalEstimate> local;
    const std::string local_csv = o.out + "/trajectory_local.csv";
    if (std::filesystem::exists(local_csv)) {
      std::vector<std::vector<double>> cols;
      if (Status st = ReadCsvColumns(local_csv,
                                     {"t_ns", "s", "y", "z", "roll", "pitch", "yaw", "sigma_axial"},
                                     {"sigma_axial"}, &cols);
          !st.ok()) {
        return spdlog::error("{}", st.message()), 2;
      }
      for (size_t i = 0; i < cols[0].size(); ++i) {
        local.push_back({static_cast<int64_t>(std::llround(cols[0][i])), cols[1][i], cols[2][i],
                         cols[3][i], cols[4][i], cols[5][i], cols[6][i], cols[7][i]});
      }
    } else {
      KnotChain own(cfg.map);
      if (Status st = ChainFromMap(mf, cfg.map, &own); !st.ok()) {
        return spdlog::error("{}: {}", map_path, st.message()), 2;
      }
      local = ProjectOntoMap(est, own);
    }
    if (Status st = EvaluateIntrinsic(local, d.groundtruth, truth, &intrinsic); !st.ok()) {
      spdlog::warn("{}: own-map evaluation skipped: {}", o.out, st.message());
    } else {
      j["own_map"] = {{"reversed", intrinsic.reversed},
                      {"cross_section_y_m", QJson(intrinsic.y)},
                      {"cross_section_z_m", QJson(intrinsic.z)},
                      {"roll_deg", QJson(intrinsic.roll_deg)},
                      {"pitch_deg", QJson(intrinsic.pitch_deg)},
                      {"yaw_deg", QJson(intrinsic.yaw_deg)},
                      {"axial_travelled_m", QJson(intrinsic.axial)},
                      {"axial_sigma_poses", intrinsic.with_sigma},
                      {"axial_nees", intrinsic.axial_nees},
                      {"axial_within_3sigma", intrinsic.within_3sigma}};
    }
    if (Status st = EvaluateAxialConsistency(est, local, d.groundtruth, truth, &axial); !st.ok()) {
      spdlog::warn("{}: axial consistency skipped: {}", o.out, st.message());
    } else {
      j["axial_world"] = {{"error_m", QJson(axial.error)},
                          {"sigma_poses", axial.with_sigma},
                          {"nees", axial.nees},
                          {"within_3sigma", axial.within_3sigma}};
    }
    j["map"] = {{"knots", me.knots},
                {"outside_truth", me.outside},
                {"radius_pct", QJson(me.radius_pct)},
                {"spine_distance_m", QJson(me.spine_distance)},
                {"inclination_deg", QJson(me.inclination_deg)},
                {"inclination_shape_deg", QJson(me.inclination_shape_deg)},
                {"profile_shift_m", me.profile_shift_m}};
  }
  if (Status st = EvaluateTags(o, d, ev, intrinsic, &j); !st.ok()) {
    return spdlog::error("{}", st.message()), 2;
  }
  if (Status st = EvaluateWalls(o, d, truth, est, &j); !st.ok()) {
    return spdlog::error("{}", st.message()), 2;
  }
  const std::string timing = o.out + "/timing.csv";
  if (std::filesystem::exists(timing)) {
    std::vector<std::vector<double>> cols;
    if (Status st = ReadCsvColumns(timing, {"total_ms"}, {}, &cols); !st.ok()) {
      return spdlog::error("{}", st.message()), 2;
    }
    std::vector<double>& ms = cols[0];
    j["latency_ms"] = QJson(Summarise(ms));
    std::sort(ms.begin(), ms.end());
    if (!ms.empty()) j["latency_ms"]["p99"] = ms[std::min(ms.size() - 1, ms.size() * 99 / 100)];
  }
  // The run's restarts and loss (`odometry`'s summary.json), for the report and the plots.
  const std::string run_summary = o.out + "/summary.json";
  if (std::filesystem::exists(run_summary)) {
    try {
      std::ifstream f(run_summary);
      const nlohmann::json r = nlohmann::json::parse(f);
      if (r.contains("restarts") && r["restarts"].is_array() && !r["restarts"].empty()) {
        j["restarts"] = r["restarts"];
      }
      if (r.contains("lost") && r["lost"].is_string() && !r["lost"].get<std::string>().empty()) {
        j["lost"] = r["lost"];
      }
    } catch (const std::exception& e) {
      spdlog::warn("{}: not read ({}); the report leaves out restarts", run_summary, e.what());
    }
  }
  // Files: summary, per-pose errors, report; then the plots.
  const std::string dir = o.out + "/evaluation";
  std::error_code ec_fs;
  std::filesystem::create_directories(dir, ec_fs);
  if (ec_fs) return spdlog::error("{}: {}", dir, ec_fs.message()), 2;
  std::ofstream(dir + "/summary.json") << j.dump(2) << "\n";
  {
    std::ofstream csv(dir + "/errors.csv");
    csv << "t,distance,s_true,axial,y,z,roll_deg,pitch_deg,yaw_deg,position\n";
    for (const PoseError& e : ev.errors) {
      csv << fmt::format("{:.6f},{:.4f},{:.4f},{:.5f},{:.5f},{:.5f},{:.4f},{:.4f},{:.4f},{:.5f}\n",
                         e.t, e.distance, e.s_true, e.axial, e.y, e.z, e.roll * 180 / M_PI,
                         e.pitch * 180 / M_PI, e.yaw * 180 / M_PI, e.position);
    }
    if (!csv) return spdlog::error("{}/errors.csv: write failed", dir), 2;
  }
  if (!knot_errors.empty()) {
    std::ofstream csv(dir + "/map_errors.csv");
    csv << "s,s_true,radius_pct,spine_distance,inclination_deg\n";
    for (const MapEvaluation::KnotError& k : knot_errors) {
      csv << fmt::format("{:.4f},{:.4f},{:.4f},{:.5f},{:.4f}\n", k.s, k.s_true, k.radius_pct,
                         k.distance, k.inclination_deg);
    }
    if (!csv) return spdlog::error("{}/map_errors.csv: write failed", dir), 2;
  }
  if (intrinsic.valid) {
    std::ofstream csv(dir + "/own_map_errors.csv");
    csv << "t,axial_travelled,y,z,roll_deg,pitch_deg,yaw_deg\n";
    for (size_t i = 0; i < intrinsic.t.size(); ++i) {
      csv << fmt::format("{:.6f},{:.5f},{:.5f},{:.5f},{:.4f},{:.4f},{:.4f}\n", intrinsic.t[i],
                         intrinsic.axial_errors[i], intrinsic.y_errors[i], intrinsic.z_errors[i],
                         intrinsic.roll_errors[i], intrinsic.pitch_errors[i],
                         intrinsic.yaw_errors[i]);
    }
    if (!csv) return spdlog::error("{}/own_map_errors.csv: write failed", dir), 2;
  }
  if (!axial.t.empty()) {
    std::ofstream csv(dir + "/axial_world.csv");
    csv << "t,axial_world,sigma_axial\n";
    for (size_t i = 0; i < axial.t.size(); ++i) {
      csv << fmt::format("{:.6f},{:.5f},{:.5f}\n", axial.t[i], axial.errors[i], axial.sigmas[i]);
    }
    if (!csv) return spdlog::error("{}/axial_world.csv: write failed", dir), 2;
  }
  std::string report = fmt::format(
      "# Evaluation of {}\n\nAgainst `{}`: {} poses over {:.1f} m ({} outside the truth's "
      "span).\n\n| metric | RMSE | median | p95 | max |\n|---|---|---|---|---|\n",
      o.out, o.gt, ev.matched, ev.distance, ev.unmatched);
  auto row = [&](const char* name, const Quantiles& q, double k, const char* unit) {
    report += fmt::format("| {} [{}] | {:.4g} | {:.4g} | {:.4g} | {:.4g} |\n", name, unit,
                          k * q.rmse, k * q.median, k * q.p95, k * q.max);
  };
  row("ATE, SE(3) aligned", ev.ate_se3, 100, "cm");
  row("ATE, 4-DoF aligned", ev.ate_4dof, 100, "cm");
  for (const RpeStat& r : ev.rpe) {
    row(fmt::format("RPE translation over {:g} m", r.segment).c_str(), r.translation, 100, "cm");
    row(fmt::format("RPE rotation over {:g} m", r.segment).c_str(), r.rotation_deg, 1, "deg");
  }
  row("axial error", ev.axial, 100, "cm");
  row("cross-section y in A(s)", ev.y, 100, "cm");
  row("cross-section z in A(s)", ev.z, 100, "cm");
  row("roll in G(s)", ev.roll_deg, 1, "deg");
  row("pitch in G(s)", ev.pitch_deg, 1, "deg");
  row("yaw in G(s)", ev.yaw_deg, 1, "deg");
  report += fmt::format(
      "\nAxial drift: {:.3f} % of distance at the end, {:.3f} % at worst (beyond 5 m). "
      "Tunnel-frame metrics after `{}` alignment.\n",
      ev.axial_drift_pct, ev.max_axial_drift_pct, o.align);
  if (j.contains("map")) {
    report += fmt::format(
        "\nMap: {} knots ({} beyond the truth); radius error RMSE {:.3f} %, spine distance "
        "RMSE {:.2f} cm, inclination RMSE {:.3f} deg (the inclination profile's shape: "
        "{:.3f} deg RMSE after the best shift along the spine, {:+.2f} m).\n",
        j["map"]["knots"].get<size_t>(), j["map"]["outside_truth"].get<size_t>(),
        j["map"]["radius_pct"]["rmse"].get<double>(),
        100 * j["map"]["spine_distance_m"]["rmse"].get<double>(),
        j["map"]["inclination_deg"]["rmse"].get<double>(),
        j["map"]["inclination_shape_deg"]["rmse"].get<double>(),
        j["map"]["profile_shift_m"].get<double>());
  }
  if (intrinsic.valid) {
    report += fmt::format(
        "\nAgainst its own map (alignment-free{}): cross-section y RMSE {:.2f} cm, z {:.2f} cm; "
        "roll {:.3f}, pitch {:.3f}, yaw {:.3f} deg (RMSE in G(s)); arc length travelled: error "
        "RMSE {:.1f} cm, max {:.1f} cm",
        intrinsic.reversed ? ", its s reversed" : "", 100 * intrinsic.y.rmse,
        100 * intrinsic.z.rmse, intrinsic.roll_deg.rmse, intrinsic.pitch_deg.rmse,
        intrinsic.yaw_deg.rmse, 100 * intrinsic.axial.rmse, 100 * intrinsic.axial.max);
    if (intrinsic.with_sigma) {
      report += fmt::format(
          "; against the reported sigma_axial ({} poses): NEES {:.2f}, {:.0f} % within 3 sigma",
          intrinsic.with_sigma, intrinsic.axial_nees, 100 * intrinsic.within_3sigma);
    }
    report += ".\n";
  }
  if (!axial.t.empty()) {
    report += fmt::format(
        "\nAxial position in the world (the estimate placed on the truth by its first pose, "
        "error along the true spine): RMSE {:.1f} cm, max {:.1f} cm",
        100 * axial.error.rmse, 100 * axial.error.max);
    if (axial.with_sigma) {
      report += fmt::format(
          "; against the reported sigma_axial ({} poses): NEES {:.2f}, {:.0f} % within 3 sigma",
          axial.with_sigma, axial.nees, 100 * axial.within_3sigma);
    }
    report += ".\n";
  }
  if (j.contains("walls") && j["walls"]["keyframes_with_wall"].get<size_t>() > 0) {
    const nlohmann::json& w = j["walls"];
    report += fmt::format(
        "\nEnd walls: {} estimated ({} seen from more than one keyframe); on the {} keyframes "
        "that measured those, the distance to the wall is off the true distance to the tube's "
        "end by RMSE {:.1f} cm, max {:.1f} cm.\n",
        w["walls"].get<size_t>(), w["walls_scored"].get<size_t>(),
        w["keyframes_with_wall"].get<size_t>(), 100 * w["distance_error_m"]["rmse"].get<double>(),
        100 * w["distance_error_m"]["max"].get<double>());
    if (w.contains("realtime_distance_error_m")) {
      report += fmt::format(
          "Real time (each keyframe right after its own scan's solve, against the wall as "
          "estimated then): RMSE {:.1f} cm, max {:.1f} cm.\n",
          100 * w["realtime_distance_error_m"]["rmse"].get<double>(),
          100 * w["realtime_distance_error_m"]["max"].get<double>());
    }
  }
  if (j.contains("tags")) {
    const nlohmann::json& t = j["tags"];
    if (t.contains("axial_in_view_m")) {
      report += fmt::format(
          "\nTags in view on {} keyframes: axial error RMS {:.1f} cm, max {:.1f} cm (tunnel "
          "alignment)",
          t["keyframes_in_view"].get<size_t>(), 100 * t["axial_in_view_m"]["rmse"].get<double>(),
          100 * t["axial_in_view_m"]["max"].get<double>());
      if (t.contains("own_map_axial_in_view_m")) {
        report += fmt::format("; travelled along the own map RMS {:.1f} cm, max {:.1f} cm",
                              100 * t["own_map_axial_in_view_m"]["rmse"].get<double>(),
                              100 * t["own_map_axial_in_view_m"]["max"].get<double>());
      }
      report += ".\n";
    }
    if (t.contains("position_error_m")) {
      report += fmt::format(
          "\nTag map: {} tags ({} not in the truth), position error RMS {:.1f} cm, max {:.1f} "
          "cm, rotation RMS {:.2f} deg.\n",
          t["mapped"].get<size_t>(), t["not_in_truth"].get<int>(),
          100 * t["position_error_m"]["rmse"].get<double>(),
          100 * t["position_error_m"]["max"].get<double>(),
          t["rotation_error_deg"]["rmse"].get<double>());
      if (t.contains("multi_view_position_error_m")) {
        report += fmt::format(
            "Tags seen from >= 2 keyframes ({}): position error RMS {:.1f} cm, max {:.1f} cm, "
            "rotation RMS {:.2f} deg.\n",
            t["multi_view_position_error_m"]["n"].get<size_t>(),
            100 * t["multi_view_position_error_m"]["rmse"].get<double>(),
            100 * t["multi_view_position_error_m"]["max"].get<double>(),
            t["multi_view_rotation_error_deg"]["rmse"].get<double>());
      }
    }
  }
  if (j.contains("restarts")) {
    std::vector<std::string> items;
    for (const auto& r : j["restarts"]) {
      const auto& at = r.value("relocalised_at_s", nlohmann::json());
      items.push_back(fmt::format("given up at {:.2f} s ({}), {}", r.value("lost_at_s", 0.0),
                                  r.value("reason", std::string()),
                                  at.is_number()
                                      ? fmt::format("re-localised at {:.2f} s", at.get<double>())
                                      : std::string("never re-localised")));
    }
    report += fmt::format("\nThe window restarted {} time(s) (dashed in the plots): {}.\n",
                          items.size(), fmt::join(items, "; "));
  }
  if (j.contains("lost")) {
    report += fmt::format("\nThe estimate was given up: {}.\n", j["lost"].get<std::string>());
  }
  if (j.contains("latency_ms")) {
    report +=
        fmt::format("\nLatency per update: median {:.2f} ms, p99 {:.2f} ms.\n",
                    j["latency_ms"]["median"].get<double>(), j["latency_ms"]["p99"].get<double>());
  }
  if (o.plots) {
    if (RunPlotScript("plot_evaluation.py", dir)) {
      report += "\n![tunnel-frame errors](errors.png)\n\n![attitude errors](attitude.png)\n";
    }
  }
  std::ofstream(dir + "/report.md") << report;
  if (o.json) {
    std::cout << j.dump(2) << std::endl;
  } else {
    std::cout << report << "\nwrote " << dir << "/{summary.json,errors.csv,report.md}"
              << (o.plots ? " and plots" : "") << std::endl;
  }
  return 0;
}

}  // namespace

void RegisterEvaluate(CLI::App& app, GlobalOptions& g) {
  auto o = std::make_shared<EvaluateOptions>();
  CLI::App* c = app.add_subcommand(
      "evaluate", "Trajectory and map errors of an estimator output against ground truth");
  c->add_option("out", o->out, "estimator output folder (trajectory.tum [map.yaml timing.csv])")
      ->required();
  c->add_option("--gt", o->gt, "dataset with ground truth")->required();
  c->add_option("--align", o->align, "tunnel-frame alignment: 4dof, se3, first or none")
      ->check(CLI::IsMember({"4dof", "se3", "first", "none"}));
  c->add_flag("--json", o->json, "print the summary as JSON");
  c->add_flag("!--no-plots", o->plots, "do not run the plotting script");
  c->callback([o, &g] { g.exit_code = RunEvaluate(*o, g.config); });
}

}  // namespace tunnelsam::app

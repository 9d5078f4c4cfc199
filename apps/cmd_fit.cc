// `tunnelsam fit-scan <scan.pcd>`: one scan -> knots (JSON) and timings.
// `tunnelsam fit-scans <dataset>`: every (n-th) scan of a dataset, and with ground truth the
// radius, tangent and cross-section centre errors per scan and in summary, for either or
// both fitters; obstacle labels against the true surface.
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "apps/commands.h"
#include "apps/evaluation.h"
#include "core/common/progress.h"
#include "core/geometry/s2.h"
#include "core/geometry/so3.h"
#include "core/io/dataset.h"
#include "core/io/map_io.h"
#include "core/io/point_cloud.h"

namespace tunnelsam::app {
namespace {

double Ms(std::chrono::steady_clock::time_point a) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - a).count();
}

std::vector<double> Vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

nlohmann::json KnotsJson(const KnotFitResult& r, const ProcessedScan& p) {
  nlohmann::json j;
  j["knots"] = nlohmann::json::array();
  for (const FittedKnot& k : r.knots) {
    nlohmann::json kj;
    kj["index"] = k.index;
    kj["r"] = Vec(k.knot.r);
    kj["t"] = Vec(k.knot.t);
    kj["rho"] = k.knot.rho;
    std::vector<double> sig;
    for (int i = 0; i < 6; ++i) sig.push_back(std::sqrt(std::max(0.0, k.covariance(i, i))));
    kj["sigma_r_t_rho"] = sig;
    kj["covariance"] = std::vector<double>(k.covariance.data(), k.covariance.data() + 36);
    kj["points"] = k.num_points;
    kj["inlier_fraction"] = k.inlier_fraction;
    kj["kappa"] = k.kappa;
    kj["mode_ratio"] = k.mode_ratio;
    kj["rms"] = k.rms;
    j["knots"].push_back(kj);
  }
  j["stop_forward"] = r.stop_forward;
  j["stop_backward"] = r.stop_backward;
  if (!r.failure.empty()) j["failure"] = r.failure;
  j["axis"] = Vec(r.axis);
  j["axis_kappa"] = r.axis_kappa;
  j["points"] = {{"input", p.stats.input},
                 {"processed", p.points.size()},
                 {"wall", r.CountLabel(PointLabel::kWall)},
                 {"obstacle", r.CountLabel(PointLabel::kObstacle)},
                 {"unmapped", r.CountLabel(PointLabel::kUnmapped)}};
  j["timing_ms"] = {{"deskew", p.stats.ms_deskew},
                    {"voxel", p.stats.ms_voxel},
                    {"normals", p.stats.ms_normals},
                    {"watson", r.stats.ms_watson},
                    {"knots", r.stats.ms_knots},
                    {"labels", r.stats.ms_labels},
                    {"knot_covariances", r.stats.ms_covariance}};
  j["solves"] = r.stats.solves;
  return j;
}

Status WriteLabelledPly(const std::string& path, const ProcessedScan& p, const KnotFitResult& r) {
  std::vector<Eigen::Vector3f> pts;
  std::vector<Eigen::Matrix<uint8_t, 3, 1>> col;
  const Eigen::Matrix<uint8_t, 3, 1> colours[3] = {
      {160, 160, 160}, {230, 40, 40}, {40, 90, 230}};  // wall, obstacle, unmapped
  for (size_t i = 0; i < p.points.size(); ++i) {
    pts.push_back(p.points[i].p);
    col.push_back(colours[static_cast<int>(r.labels[i])]);
  }
  // The knots' spines as short green polylines of points.
  for (const FittedKnot& k : r.knots) {
    for (int s = -10; s <= 10; ++s) {
      pts.push_back((k.knot.r + k.knot.t * (0.02 * s)).cast<float>());
      col.push_back({40, 200, 40});
    }
  }
  return WritePointsPly(path, pts, &col);
}

struct FitScanOptions {
  std::string pcd, calib, ply;
  std::string method;
};

int RunFitScan(const FitScanOptions& o, const Config& cfg) {
  LidarScan scan;
  if (Status st = ReadLidarPcd(o.pcd, &scan); !st.ok()) return spdlog::error("{}", st.message()), 2;
  LidarCalibration calib;
  if (!o.calib.empty()) {
    if (Status st = ReadLidarCalibration(o.calib, &calib); !st.ok()) {
      return spdlog::error("{}", st.message()), 2;
    }
  }
  KnotFitConfig kc = cfg.knots;
  kc.chord = cfg.map.chord;
  if (!o.method.empty()) kc.method = o.method;
  ProcessedScan p;
  const auto t0 = std::chrono::steady_clock::now();
  if (Status st = PreprocessScan(scan, calib, cfg.lidar, nullptr, &p); !st.ok()) {
    return spdlog::error("{}: {}", o.pcd, st.message()), 2;
  }
  KnotFitResult r;
  if (Status st = FitTunnelKnots(p, kc, nullptr, &r); !st.ok()) {
    return spdlog::error("{}", st.message()), 2;
  }
  nlohmann::json j = KnotsJson(r, p);
  j["timing_ms"]["total"] = Ms(t0);
  j["method"] = kc.method;
  j["file"] = o.pcd;
  if (!r.failure.empty()) spdlog::warn("{}: {}", o.pcd, r.failure);
  if (!o.ply.empty()) {
    if (Status st = WriteLabelledPly(o.ply, p, r); !st.ok()) {
      return spdlog::error("{}", st.message()), 2;
    }
  }
  std::cout << j.dump(2) << std::endl;
  return 0;
}

struct FitScansOptions {
  std::string dataset, csv;
  std::string method = "knots";  // knots, segments or both
  int every = 1;
  int max_scans = 0;
  bool json = false;
};

// Everything fit-scans accumulates for one fitter.
struct MethodSummary {
  std::vector<double> radius_pct, tangent_deg, centre_cm;  // all knots
  std::vector<double> root_radius_pct, root_tangent_deg, root_centre_cm;
  std::vector<double> nees;  // centre error^2 / (predicted cross-section variance), per knot
  std::vector<double> nees_tangent;  // the same for the tangent
  std::vector<double> ms_total, ms_watson, ms_knots, ms_labels, knots_per_scan;
  size_t beyond_end = 0, failures = 0;
  double max_tangent_near_end = 0;  // knots within 2 m of the truth's end (gate)
  size_t obstacle_true = 0, obstacle_flagged = 0, wall_true = 0, wall_flagged = 0;
};

nlohmann::json QuantJson(const std::vector<double>& v) {
  const Quantiles q = Summarise(v);
  return {{"median", q.median}, {"p95", q.p95}, {"max", q.max}, {"n", q.n}};
}

int RunFitScans(const FitScansOptions& o, const Config& cfg) {
  Dataset d;
  if (Status st = OpenDataset(o.dataset, &d); !st.ok()) return spdlog::error("{}", st.message()), 2;
  if (!d.has_lidar() || !d.lidar_calibration) {
    spdlog::error("{}: no lidar0 scans or calibration", o.dataset);
    return 2;
  }
  std::optional<KnotChain> truth;
  if (d.groundtruth_map) {
    KnotChain chain(cfg.map);
    if (Status st = ChainFromMap(*d.groundtruth_map, cfg.map, &chain); !st.ok()) {
      spdlog::warn("{}: ground-truth map unusable: {}", o.dataset, st.message());
    } else {
      truth = std::move(chain);
    }
  }
  const bool have_gt = truth && !d.groundtruth.empty();
  if (!have_gt) spdlog::warn("{}: no ground truth: fitting only, no errors", o.dataset);
  std::vector<std::string> methods;
  if (o.method == "both") {
    methods = {"knots", "segments"};
  } else {
    methods = {o.method};
  }
  const LidarCalibration& calib = *d.lidar_calibration;
  const Pose T_B_L = calib.T_lidar_imu.Inverse();
  const double scan_dt = 1.0 / std::max(1.0, calib.rate);
  std::vector<MethodSummary> sums(methods.size());
  std::ofstream csv;
  if (!o.csv.empty()) {
    csv.open(o.csv);
    if (!csv) return spdlog::error("{}: cannot write", o.csv), 2;
    csv << "method,scan,t_ns,knots,root_radius_pct,root_tangent_deg,root_centre_cm,"
           "median_radius_pct,median_tangent_deg,median_centre_cm,beyond_end,obstacles,"
           "stop_forward,stop_backward,ms_total\n";
  }
  std::vector<size_t> picks;
  for (size_t i = 0; i < d.lidar_scans.size(); i += std::max(1, o.every)) picks.push_back(i);
  if (o.max_scans > 0 && picks.size() > static_cast<size_t>(o.max_scans)) {
    picks.resize(o.max_scans);
  }
  ProgressBar bar("fit-scans", picks.size());
  size_t skipped = 0;
  for (size_t pi = 0; pi < picks.size(); ++pi) {
    bar.Update(pi);
    const size_t i = picks[pi];
    LidarScan scan;
    if (Status st = d.LoadLidarScan(i, &scan); !st.ok()) {
      spdlog::warn("skipping scan {}: {}", i, st.message());
      ++skipped;
      continue;
    }
    // Ground-truth lidar pose at the scan start and the constant twist over the scan (the
    // estimator will take it from the IMU; here it isolates the fitter's own errors).
    Pose T_W_L0, T_W_L1;
    bool pose_ok = false;
    ScanMotion motion;
    if (!d.groundtruth.empty()) {
      Pose a, b;
      if (InterpolateGroundTruth(d.groundtruth, scan.t_ns, &a) &&
          InterpolateGroundTruth(d.groundtruth, scan.t_ns + int64_t(scan_dt * 1e9), &b)) {
        T_W_L0 = a * T_B_L;
        T_W_L1 = b * T_B_L;
        const Pose rel = T_W_L0.Inverse() * T_W_L1;
        motion.v_L = rel.p / scan_dt;
        motion.omega_L = so3::LogQuat(rel.q) / scan_dt;
        pose_ok = true;
      }
    }
    const auto t0 = std::chrono::steady_clock::now();
    ProcessedScan p;
    if (Status st = PreprocessScan(scan, calib, cfg.lidar, pose_ok ? &motion : nullptr, &p);
        !st.ok()) {
      spdlog::warn("skipping scan {}: {}", i, st.message());
      ++skipped;
      continue;
    }
    const double ms_pre = Ms(t0);
    for (size_t m = 0; m < methods.size(); ++m) {
      MethodSummary& S = sums[m];
      KnotFitConfig kc = cfg.knots;
      kc.chord = cfg.map.chord;
      kc.method = methods[m];
      KnotFitResult r;
      const auto t1 = std::chrono::steady_clock::now();
      if (Status st = FitTunnelKnots(p, kc, nullptr, &r); !st.ok()) {
        return spdlog::error("{}", st.message()), 2;
      }
      const double ms_total = ms_pre + Ms(t1);
      S.ms_total.push_back(ms_total);
      S.ms_watson.push_back(r.stats.ms_watson);
      S.ms_knots.push_back(r.stats.ms_knots);
      S.ms_labels.push_back(r.stats.ms_labels);
      S.knots_per_scan.push_back(static_cast<double>(r.knots.size()));
      if (!r.failure.empty()) {
        ++S.failures;
        spdlog::debug("scan {} ({}): {}", i, methods[m], r.failure);
      }
      std::vector<double> rad, tan, cen;
      KnotError root_err;
      bool have_root = false;
      size_t beyond = 0;
      if (have_gt && pose_ok) {
        for (const FittedKnot& k : r.knots) {
          Knot kw;
          kw.r = T_W_L0 * k.knot.r;
          kw.t = T_W_L0.q * k.knot.t;
          kw.rho = k.knot.rho;
          const KnotError e = CompareKnot(kw, *truth);
          if (e.beyond_end) {
            ++beyond;
            continue;  // no truth to compare with (behind the gate / past an open end)
          }
          if (truth->s_back() - e.s < 2.0) {
            S.max_tangent_near_end = std::max(S.max_tangent_near_end, e.tangent_deg);
          }
          rad.push_back(100 * e.radius_rel);
          tan.push_back(e.tangent_deg);
          cen.push_back(100 * e.centre);
          // NEES of the centre in the cross-section plane (2 dof) with the knot covariance.
          const SpinePoint sp = truth->ClosestPoint(kw.r);
          const Eigen::Vector3d err_L = T_W_L0.q.inverse() * (kw.r - sp.position);
          const Eigen::Vector3d t_L = k.knot.t.normalized();
          Eigen::Vector3d e1 = t_L.unitOrthogonal(), e2 = t_L.cross(e1);
          Eigen::Matrix<double, 2, 3> P;
          P << e1.transpose(), e2.transpose();
          const Eigen::Matrix2d C = P * k.covariance.topLeftCorner<3, 3>() * P.transpose();
          const Eigen::Vector2d ev = P * err_L;
          if (C.determinant() > 0) S.nees.push_back(ev.dot(C.inverse() * ev) / 2);
          // Tangent NEES (2 dof) in the knot's chart: s2::TangentBasis(t)^T Log_t(t_true).
          Eigen::Vector3d tt_L = T_W_L0.q.inverse() * sp.tangent;
          if (tt_L.dot(t_L) < 0) tt_L = -tt_L;
          const Eigen::Vector2d et = s2::TangentBasis(t_L).transpose() * s2::Log(t_L, tt_L);
          const Eigen::Matrix2d Ct = k.covariance.block<2, 2>(3, 3);
          if (Ct.determinant() > 0) S.nees_tangent.push_back(et.dot(Ct.inverse() * et) / 2);
          if (k.index == 0) {
            root_err = e;
            have_root = true;
          }
        }
        S.beyond_end += beyond;
        S.radius_pct.insert(S.radius_pct.end(), rad.begin(), rad.end());
        S.tangent_deg.insert(S.tangent_deg.end(), tan.begin(), tan.end());
        S.centre_cm.insert(S.centre_cm.end(), cen.begin(), cen.end());
        if (have_root) {
          S.root_radius_pct.push_back(100 * root_err.radius_rel);
          S.root_tangent_deg.push_back(root_err.tangent_deg);
          S.root_centre_cm.push_back(100 * root_err.centre);
        }
        // Labels against the true surface: obstacle truth = more than 15 cm off the wall,
        // wall truth = within 5 cm (both within the truth's span and the fitted chain's).
        if (!r.knots.empty()) {
          for (size_t q = 0; q < p.points.size(); ++q) {
            if (r.labels[q] == PointLabel::kUnmapped) continue;
            const Eigen::Vector3d pw = T_W_L0 * p.points[q].p.cast<double>();
            const SpinePoint sp = truth->ClosestPoint(pw);
            if (sp.beyond_end) continue;
            const double off = std::abs(sp.distance - sp.radius);
            const bool flagged = r.labels[q] == PointLabel::kObstacle;
            if (off > 0.15) {
              ++S.obstacle_true;
              S.obstacle_flagged += flagged;
            } else if (off < 0.05) {
              ++S.wall_true;
              S.wall_flagged += flagged;
            }
          }
        }
      }
      if (csv) {
        auto med = [](const std::vector<double>& v) { return Summarise(v).median; };
        csv << methods[m] << "," << i << "," << scan.t_ns << "," << r.knots.size() << ","
            << (have_root ? 100 * root_err.radius_rel : NAN) << ","
            << (have_root ? root_err.tangent_deg : NAN) << ","
            << (have_root ? 100 * root_err.centre : NAN) << "," << med(rad) << "," << med(tan)
            << "," << med(cen) << "," << beyond << "," << r.CountLabel(PointLabel::kObstacle)
            << ",\"" << r.stop_forward << "\",\"" << r.stop_backward << "\"," << ms_total << "\n";
      }
    }
  }
  bar.Finish();
  nlohmann::json out;
  out["dataset"] = o.dataset;
  out["scans"] = picks.size() - skipped;
  out["skipped"] = skipped;
  for (size_t m = 0; m < methods.size(); ++m) {
    const MethodSummary& S = sums[m];
    nlohmann::json j;
    j["failures"] = S.failures;
    j["knots_per_scan"] = QuantJson(S.knots_per_scan);
    j["timing_ms"] = {{"total_with_preprocess", QuantJson(S.ms_total)},
                      {"watson", QuantJson(S.ms_watson)},
                      {"knots", QuantJson(S.ms_knots)},
                      {"labels", QuantJson(S.ms_labels)}};
    if (have_gt) {
      j["radius_error_pct"] = QuantJson(S.radius_pct);
      j["tangent_error_deg"] = QuantJson(S.tangent_deg);
      j["centre_error_cm"] = QuantJson(S.centre_cm);
      j["root"] = {{"radius_error_pct", QuantJson(S.root_radius_pct)},
                   {"tangent_error_deg", QuantJson(S.root_tangent_deg)},
                   {"centre_error_cm", QuantJson(S.root_centre_cm)}};
      j["centre_nees_2dof"] = QuantJson(S.nees);
      j["tangent_nees_2dof"] = QuantJson(S.nees_tangent);
      j["knots_beyond_truth_end"] = S.beyond_end;
      j["max_tangent_error_within_2m_of_end_deg"] = S.max_tangent_near_end;
      j["obstacle_recall"] =
          S.obstacle_true ? double(S.obstacle_flagged) / S.obstacle_true : std::nan("");
      j["wall_false_flag_rate"] = S.wall_true ? double(S.wall_flagged) / S.wall_true : std::nan("");
      j["obstacle_points_true"] = S.obstacle_true;
    }
    out[methods[m]] = j;
  }
  if (o.json) {
    std::cout << out.dump(2) << std::endl;
    return 0;
  }
  std::printf("%zu scans of %s%s\n", picks.size() - skipped, o.dataset.c_str(),
              have_gt ? " against ground truth" : "");
  std::printf("%-38s", "");
  for (const std::string& m : methods) std::printf("%26s", m.c_str());
  std::printf("\n");
  auto row = [&](const char* name, auto get) {
    std::printf("%-38s", name);
    for (const MethodSummary& S : sums) {
      const Quantiles q = Summarise(get(S));
      std::printf("   %9.3f / %9.3f   ", q.median, q.p95);
    }
    std::printf("\n");
  };
  std::printf("%-38s", "(median / p95)");
  std::printf("\n");
  if (have_gt) {
    row("radius error [%]", [](const MethodSummary& S) { return S.radius_pct; });
    row("tangent error [deg]", [](const MethodSummary& S) { return S.tangent_deg; });
    row("cross-section centre error [cm]", [](const MethodSummary& S) { return S.centre_cm; });
    row("root knot radius error [%]", [](const MethodSummary& S) { return S.root_radius_pct; });
    row("root knot tangent error [deg]", [](const MethodSummary& S) { return S.root_tangent_deg; });
    row("root knot centre error [cm]", [](const MethodSummary& S) { return S.root_centre_cm; });
    row("centre NEES / dof (median ideal 0.69)", [](const MethodSummary& S) { return S.nees; });
    row("tangent NEES / dof", [](const MethodSummary& S) { return S.nees_tangent; });
  }
  row("knots per scan", [](const MethodSummary& S) { return S.knots_per_scan; });
  row("time incl. preprocessing [ms]", [](const MethodSummary& S) { return S.ms_total; });
  row("  watson [ms]", [](const MethodSummary& S) { return S.ms_watson; });
  row("  knots [ms]", [](const MethodSummary& S) { return S.ms_knots; });
  if (have_gt) {
    std::printf("%-38s", "knots beyond the truth's end (gate)");
    for (const MethodSummary& S : sums) std::printf("%26zu", S.beyond_end);
    std::printf("\n%-38s", "max tangent error within 2 m of end");
    for (const MethodSummary& S : sums) std::printf("%26.2f", S.max_tangent_near_end);
    std::printf("\n%-38s", "obstacle points flagged (recall)");
    for (const MethodSummary& S : sums) {
      std::printf("%26s",
                  fmt::format("{:.3f} of {}",
                              S.obstacle_true ? double(S.obstacle_flagged) / S.obstacle_true : 0.0,
                              S.obstacle_true)
                      .c_str());
    }
    std::printf("\n%-38s", "wall points flagged (false rate)");
    for (const MethodSummary& S : sums) {
      std::printf("%26.4f", S.wall_true ? double(S.wall_flagged) / S.wall_true : 0.0);
    }
    std::printf("\n");
  }
  std::printf("%-38s", "scans without a root knot");
  for (const MethodSummary& S : sums) std::printf("%26zu", S.failures);
  std::printf("\n");
  return 0;
}

}  // namespace

void RegisterFit(CLI::App& app, GlobalOptions& g) {
  auto one = std::make_shared<FitScanOptions>();
  CLI::App* fs = app.add_subcommand("fit-scan", "Fit tunnel knots to one lidar scan (JSON)");
  fs->add_option("scan", one->pcd, "PCD file (x y z [intensity ring t])")->required();
  fs->add_option("--calib", one->calib, "lidar calibration YAML (noise model; default VLP-16)");
  fs->add_option("--ply", one->ply, "write the labelled points and knot spines (PLY)");
  fs->add_option("--method", one->method, "knots (thesis 7.4) or segments (thesis 6.4)")
      ->check(CLI::IsMember({"knots", "segments"}));
  fs->callback([one, &g] { g.exit_code = RunFitScan(*one, g.config); });

  auto all = std::make_shared<FitScansOptions>();
  CLI::App* fa = app.add_subcommand(
      "fit-scans", "Fit every scan of a dataset; errors against ground truth when present");
  fa->add_option("dataset", all->dataset, "dataset folder")->required();
  fa->add_option("--method", all->method, "knots, segments or both")
      ->check(CLI::IsMember({"knots", "segments", "both"}));
  fa->add_option("--every", all->every, "use every n-th scan")->check(CLI::PositiveNumber);
  fa->add_option("--max-scans", all->max_scans, "stop after this many scans (0: all)");
  fa->add_option("--csv", all->csv, "per-scan rows to this CSV file");
  fa->add_flag("--json", all->json, "print the summary as JSON");
  fa->callback([all, &g] { g.exit_code = RunFitScans(*all, g.config); });
}

}  // namespace tunnelsam::app

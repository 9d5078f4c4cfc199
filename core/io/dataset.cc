#include "core/io/dataset.h"

#include <algorithm>
#include <filesystem>

#include "core/io/yaml_util.h"

namespace tunnelsam {
namespace fs = std::filesystem;

std::string Dataset::LidarScanPath(size_t i, int lidar) const {
  const auto& files = lidar == 0 ? lidar_scans : extra_lidars.at(lidar - 1).scans;
  return root + "/mav0/lidar" + std::to_string(lidar) + "/data/" + files.at(i).filename;
}
std::string Dataset::CameraImagePath(size_t cam, size_t i) const {
  return root + "/mav0/" + cameras.at(cam).name + "/data/" + camera_frames.at(cam).at(i).filename;
}
Status Dataset::LoadLidarScan(size_t i, LidarScan* scan, PcdReadReport* report, int lidar) const {
  TS_RETURN_IF_ERROR(ReadLidarPcd(LidarScanPath(i, lidar), scan, report));
  scan->t_ns = (lidar == 0 ? lidar_scans : extra_lidars.at(lidar - 1).scans)[i].t_ns;
  return Status::Ok();
}
Status Dataset::LoadCameraImage(size_t cam, size_t i, GrayImage* img) const {
  return ReadGrayImage(CameraImagePath(cam, i), img);
}

Status OpenDataset(const std::string& root_in, Dataset* out) {
  Dataset d;
  d.root = fs::path(root_in).lexically_normal().string();
  if (!d.root.empty() && d.root.back() == '/') d.root.pop_back();
  if (!fs::is_directory(d.root)) {
    return Status::Error(root_in + ": dataset folder does not exist");
  }
  const std::string yaml = d.root + "/dataset.yaml";
  if (fs::exists(yaml)) {
    const Status st = yaml_util::Guard(yaml, [&]() -> Status {
      YAML::Node n;
      TS_RETURN_IF_ERROR(yaml_util::Load(yaml, &n));
      TS_RETURN_IF_ERROR(yaml_util::GetString(yaml, n, "name", &d.name, false));
      TS_RETURN_IF_ERROR(yaml_util::GetString(yaml, n, "description", &d.description, false));
      if (n["sensors"]) {
        if (!n["sensors"].IsSequence()) {
          return Status::Error(
              Where(yaml, yaml_util::Line(n["sensors"]), "'sensors' must be a list"));
        }
        for (const auto& s : n["sensors"]) d.declared_sensors.push_back(s.as<std::string>());
      }
      yaml_util::WarnUnknownKeys(
          yaml, n, {"name", "description", "sensors", "units", "seed", "generator", "preset"},
          &d.warnings);
      return Status::Ok();
    });
    TS_RETURN_IF_ERROR(st);
  } else {
    d.warnings.push_back(yaml + ": missing (plain EuRoC layout assumed)");
    d.name = fs::path(d.root).filename().string();
  }
  auto declared = [&](const std::string& s) {
    return std::find(d.declared_sensors.begin(), d.declared_sensors.end(), s) !=
           d.declared_sensors.end();
  };
  const std::string mav = d.root + "/mav0";

  // IMU
  const std::string imu_csv = mav + "/imu0/data.csv";
  if (fs::exists(imu_csv)) {
    TS_RETURN_IF_ERROR(ReadImuCsv(imu_csv, &d.imu));
    const std::string cal = d.root + "/calib/imu.yaml";
    if (fs::exists(cal)) {
      ImuCalibration c;
      TS_RETURN_IF_ERROR(ReadImuCalibration(cal, &c, &d.warnings));
      d.imu_calibration = c;
    } else {
      d.warnings.push_back(cal + ": missing; IMU noise parameters unknown");
    }
  } else if (declared("imu0")) {
    return Status::Error(imu_csv + ": missing, but dataset.yaml declares sensor imu0");
  }

  // Lidars: lidar0, and any further lidarN with data and an entry in calib/lidar.yaml.
  const std::string lidar_cal = d.root + "/calib/lidar.yaml";
  for (int k = 0;; ++k) {
    const std::string name = "lidar" + std::to_string(k);
    const std::string csv = mav + "/" + name + "/data.csv";
    if (!fs::exists(csv)) {
      if (declared(name)) {
        return Status::Error(csv + ": missing, but dataset.yaml declares sensor " + name);
      }
      if (k == 0) continue;
      break;
    }
    if (!fs::exists(lidar_cal)) {
      return Status::Error(lidar_cal + ": missing, but " + name + " data is present");
    }
    Dataset::LidarStream ls;
    TS_RETURN_IF_ERROR(ReadStampedFilesCsv(csv, mav + "/" + name + "/data", &ls.scans));
    TS_RETURN_IF_ERROR(ReadLidarCalibration(lidar_cal, &ls.calibration, &d.warnings, name));
    if (k == 0) {
      d.lidar_scans = std::move(ls.scans);
      d.lidar_calibration = ls.calibration;
    } else {
      d.extra_lidars.push_back(std::move(ls));
    }
  }

  // Cameras: every camN folder with a data.csv needs a camchain entry.
  const std::string camchain = d.root + "/calib/camchain.yaml";
  std::vector<CameraCalibration> cams;
  if (fs::exists(camchain)) TS_RETURN_IF_ERROR(ReadCameraChain(camchain, &cams, &d.warnings));
  for (CameraCalibration& c : cams) {
    const std::string csv = mav + "/" + c.name + "/data.csv";
    if (!fs::exists(csv)) {
      if (declared(c.name)) {
        return Status::Error(csv + ": missing, but dataset.yaml declares sensor " + c.name);
      }
      d.warnings.push_back(camchain + ": " + c.name + " has no data (" + csv + " missing)");
      continue;
    }
    std::vector<StampedFile> frames;
    TS_RETURN_IF_ERROR(ReadStampedFilesCsv(csv, mav + "/" + c.name + "/data", &frames));
    d.cameras.push_back(std::move(c));
    d.camera_frames.push_back(std::move(frames));
  }
  if (fs::is_directory(mav)) {
    for (const auto& e : fs::directory_iterator(mav)) {
      const std::string n = e.path().filename().string();
      if (n.rfind("cam", 0) != 0 || !fs::exists(e.path() / "data.csv")) continue;
      const bool known = std::any_of(d.cameras.begin(), d.cameras.end(),
                                     [&](const CameraCalibration& c) { return c.name == n; });
      if (!known) {
        return Status::Error(e.path().string() + ": camera data without an entry in " + camchain);
      }
    }
  }

  // Ground truth
  const std::string gt = mav + "/state_groundtruth_estimate0/data.csv";
  if (fs::exists(gt)) TS_RETURN_IF_ERROR(ReadGroundTruthCsv(gt, &d.groundtruth));
  const std::string gt_map = d.root + "/groundtruth/map.yaml";
  if (fs::exists(gt_map)) {
    MapFile m;
    TS_RETURN_IF_ERROR(ReadMapYaml(gt_map, &m));
    d.groundtruth_map = m;
  }
  *out = std::move(d);
  return Status::Ok();
}

// ---------------- DatasetWriter ----------------

DatasetWriter::~DatasetWriter() { Close(); }

Status DatasetWriter::Create(const std::string& root, const std::string& name,
                             const std::string& description,
                             const std::vector<std::string>& sensors,
                             std::unique_ptr<DatasetWriter>* out) {
  std::error_code ec;
  if (fs::exists(root) && !fs::is_empty(root)) {
    return Status::Error(root + ": output folder exists and is not empty");
  }
  fs::create_directories(root + "/calib", ec);
  if (ec) return Status::Error(root + ": cannot create folder (" + ec.message() + ")");
  std::ofstream y(root + "/dataset.yaml");
  if (!y) return Status::Error(root + "/dataset.yaml: cannot open for writing");
  y << "name: " << name << "\ndescription: \"" << description << "\"\nsensors: [";
  for (size_t i = 0; i < sensors.size(); ++i) y << (i ? ", " : "") << sensors[i];
  y << "]\nunits: \"SI; timestamps in integer nanoseconds\"\n";
  auto w = std::unique_ptr<DatasetWriter>(new DatasetWriter());
  w->root_ = root;
  *out = std::move(w);
  return y ? Status::Ok() : Status::Error(root + "/dataset.yaml: write failed");
}

Status DatasetWriter::WriteImuCalibration(const ImuCalibration& c) {
  return tunnelsam::WriteImuCalibration(root_ + "/calib/imu.yaml", c);
}
Status DatasetWriter::WriteCameraChain(const std::vector<CameraCalibration>& cams) {
  return tunnelsam::WriteCameraChain(root_ + "/calib/camchain.yaml", cams);
}
Status DatasetWriter::WriteLidarCalibration(const LidarCalibration& c) {
  return tunnelsam::WriteLidarCalibration(root_ + "/calib/lidar.yaml", c);
}
Status DatasetWriter::WriteLidarCalibrations(const std::vector<LidarCalibration>& cs) {
  return tunnelsam::WriteLidarCalibrations(root_ + "/calib/lidar.yaml", cs);
}
Status DatasetWriter::WriteGroundTruthMap(const MapFile& map) {
  std::error_code ec;
  fs::create_directories(root_ + "/groundtruth", ec);
  return WriteMapYaml(root_ + "/groundtruth/map.yaml", map);
}

Status DatasetWriter::OpenStream(const std::string& rel_csv, const std::string& header, Stream* s) {
  if (s->file.is_open()) return Status::Ok();
  const fs::path p = fs::path(root_) / rel_csv;
  std::error_code ec;
  fs::create_directories(p.parent_path(), ec);
  s->file.open(p);
  if (!s->file) return Status::Error(p.string() + ": cannot open for writing");
  s->file.precision(17);
  s->file << header << '\n';
  return Status::Ok();
}

Status DatasetWriter::CheckOrder(const std::string& what, Stream* s, int64_t t) {
  if (s->any && t <= s->last_t) {
    return Status::Error(root_ + ": " + what + " stamp " + std::to_string(t) +
                         " not after the previous " + std::to_string(s->last_t));
  }
  s->any = true;
  s->last_t = t;
  return Status::Ok();
}

Status DatasetWriter::AddImu(const ImuSample& s) {
  TS_RETURN_IF_ERROR(OpenStream("mav0/imu0/data.csv", kImuCsvHeader, &imu_));
  TS_RETURN_IF_ERROR(CheckOrder("imu0", &imu_, s.t_ns));
  WriteImuRow(imu_.file, s);
  return Status::Ok();
}

Status DatasetWriter::AddLidarScan(const LidarScan& scan, int lidar) {
  if (lidar < 0) return Status::Error("AddLidarScan: negative lidar index");
  if (lidars_.size() <= static_cast<size_t>(lidar)) lidars_.resize(lidar + 1);
  const std::string name = "lidar" + std::to_string(lidar);
  TS_RETURN_IF_ERROR(
      OpenStream("mav0/" + name + "/data.csv", "#timestamp [ns],filename", &lidars_[lidar]));
  TS_RETURN_IF_ERROR(CheckOrder(name, &lidars_[lidar], scan.t_ns));
  const std::string fname = std::to_string(scan.t_ns) + ".pcd";
  std::error_code ec;
  fs::create_directories(root_ + "/mav0/" + name + "/data", ec);
  TS_RETURN_IF_ERROR(WriteLidarPcd(root_ + "/mav0/" + name + "/data/" + fname, scan));
  lidars_[lidar].file << scan.t_ns << ',' << fname << '\n';
  return Status::Ok();
}

Status DatasetWriter::AddImage(int cam, int64_t t_ns, const GrayImage& img) {
  if (cam < 0) return Status::Error("AddImage: negative camera index");
  if (cams_.size() <= static_cast<size_t>(cam)) cams_.resize(cam + 1);
  const std::string name = "cam" + std::to_string(cam);
  TS_RETURN_IF_ERROR(
      OpenStream("mav0/" + name + "/data.csv", "#timestamp [ns],filename", &cams_[cam]));
  TS_RETURN_IF_ERROR(CheckOrder(name, &cams_[cam], t_ns));
  const std::string fname = std::to_string(t_ns) + ".png";
  std::error_code ec;
  fs::create_directories(root_ + "/mav0/" + name + "/data", ec);
  TS_RETURN_IF_ERROR(WriteGrayImage(root_ + "/mav0/" + name + "/data/" + fname, img));
  cams_[cam].file << t_ns << ',' << fname << '\n';
  return Status::Ok();
}

Status DatasetWriter::AddGroundTruth(const GroundTruthState& g) {
  TS_RETURN_IF_ERROR(
      OpenStream("mav0/state_groundtruth_estimate0/data.csv", kGroundTruthCsvHeader, &gt_));
  TS_RETURN_IF_ERROR(CheckOrder("ground truth", &gt_, g.t_ns));
  WriteGroundTruthRow(gt_.file, g);
  return Status::Ok();
}

Status DatasetWriter::Close() {
  bool ok = true;
  auto close = [&](Stream& s) {
    if (s.file.is_open()) {
      s.file.flush();
      ok = ok && static_cast<bool>(s.file);
      s.file.close();
    }
  };
  close(imu_);
  close(gt_);
  for (Stream& s : lidars_) close(s);
  for (Stream& s : cams_) close(s);
  return ok ? Status::Ok() : Status::Error(root_ + ": writing a CSV file failed");
}

// ---------------- statistics ----------------

StreamStats ComputeStreamStats(const std::string& name, const std::vector<int64_t>& t,
                               double gap_factor, size_t keep_gaps) {
  StreamStats s;
  s.name = name;
  s.count = t.size();
  if (t.empty()) return s;
  s.t_first = t.front();
  s.t_last = t.back();
  s.duration_s = (t.back() - t.front()) * 1e-9;
  if (t.size() < 2) return s;
  std::vector<double> dt(t.size() - 1);
  for (size_t i = 0; i + 1 < t.size(); ++i) dt[i] = (t[i + 1] - t[i]) * 1e-9;
  std::vector<double> sorted = dt;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  s.median_dt_s = sorted[sorted.size() / 2];
  s.rate_hz = s.median_dt_s > 0 ? 1.0 / s.median_dt_s : 0;
  std::vector<std::pair<int64_t, double>> gaps;
  for (size_t i = 0; i < dt.size(); ++i) {
    s.max_dt_s = std::max(s.max_dt_s, dt[i]);
    if (dt[i] > gap_factor * s.median_dt_s) gaps.emplace_back(t[i], dt[i]);
  }
  s.num_gaps = gaps.size();
  std::sort(gaps.begin(), gaps.end(), [](auto& a, auto& b) { return a.second > b.second; });
  if (gaps.size() > keep_gaps) gaps.resize(keep_gaps);
  s.largest_gaps = gaps;
  return s;
}

}  // namespace tunnelsam

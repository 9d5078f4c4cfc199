// A dataset directory in the layout of DATASET_FORMAT.md (ASL/EuRoC + lidar + Kalibr
// calibration): reading its index (CSV lists, calibration, ground truth) and writing one
// in a streaming way (bounded memory, for the simulator).
#pragma once

#include <fstream>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/io/calibration.h"
#include "core/io/csv.h"
#include "core/io/image.h"
#include "core/io/map_io.h"
#include "core/io/point_cloud.h"

namespace tunnelsam {

struct Dataset {
  std::string root;
  std::string name, description;
  std::vector<std::string> declared_sensors;  // from dataset.yaml "sensors"

  std::optional<ImuCalibration> imu_calibration;
  std::vector<ImuSample> imu;
  std::optional<LidarCalibration> lidar_calibration;
  std::vector<StampedFile> lidar_scans;
  // Further lidars lidar1, lidar2, ... (e.g. planar scanners); lidar0 is the one above.
  struct LidarStream {
    LidarCalibration calibration;
    std::vector<StampedFile> scans;
  };
  std::vector<LidarStream> extra_lidars;
  std::vector<CameraCalibration> cameras;
  std::vector<std::vector<StampedFile>> camera_frames;  // per entry of `cameras`
  std::vector<GroundTruthState> groundtruth;
  std::optional<MapFile> groundtruth_map;

  std::vector<std::string> warnings;  // unknown keys, missing optional parts

  bool has_imu() const { return !imu.empty(); }
  bool has_lidar() const { return !lidar_scans.empty(); }
  // lidar 0 is lidar0, k > 0 is extra_lidars[k - 1].
  std::string LidarScanPath(size_t i, int lidar = 0) const;
  std::string CameraImagePath(size_t cam, size_t i) const;
  Status LoadLidarScan(size_t i, LidarScan* scan, PcdReadReport* report = nullptr,
                       int lidar = 0) const;
  Status LoadCameraImage(size_t cam, size_t i, GrayImage* img) const;
};

// Reads the index of the dataset at `root`. Folders may be absent (a sensor that is not
// there is simply not loaded), but a sensor declared in dataset.yaml must be present, and
// everything present must parse. Listed scan/image files are checked for existence.
Status OpenDataset(const std::string& root, Dataset* out);

// Streams a dataset to disk. Call the Add* methods in any interleaving; each stream must
// be time-ordered. Close() (or the destructor) flushes the CSV files.
class DatasetWriter {
 public:
  ~DatasetWriter();
  // Creates root and writes dataset.yaml. Fails if root exists and is not empty.
  static Status Create(const std::string& root, const std::string& name,
                       const std::string& description, const std::vector<std::string>& sensors,
                       std::unique_ptr<DatasetWriter>* out);
  const std::string& root() const { return root_; }

  Status WriteImuCalibration(const ImuCalibration& c);
  Status WriteCameraChain(const std::vector<CameraCalibration>& cams);
  Status WriteLidarCalibration(const LidarCalibration& c);
  Status WriteLidarCalibrations(const std::vector<LidarCalibration>& cs);
  Status WriteGroundTruthMap(const MapFile& map);

  Status AddImu(const ImuSample& s);
  Status AddLidarScan(const LidarScan& scan, int lidar = 0);
  Status AddImage(int cam, int64_t t_ns, const GrayImage& img);
  Status AddGroundTruth(const GroundTruthState& s);
  Status Close();

 private:
  struct Stream {
    std::ofstream file;
    int64_t last_t = 0;
    bool any = false;
  };
  Status OpenStream(const std::string& rel_csv, const std::string& header, Stream* s);
  Status CheckOrder(const std::string& what, Stream* s, int64_t t);

  std::string root_;
  Stream imu_, gt_;
  std::vector<Stream> lidars_, cams_;
};

// Per-stream timing statistics, for `tunnelsam info` and sanity checks.
struct StreamStats {
  std::string name;
  size_t count = 0;
  int64_t t_first = 0, t_last = 0;
  double duration_s = 0;
  double median_dt_s = 0, rate_hz = 0, max_dt_s = 0;
  size_t num_gaps = 0;  // intervals longer than gap_factor * median
  std::vector<std::pair<int64_t, double>> largest_gaps;  // (stamp before gap, gap [s])
};
StreamStats ComputeStreamStats(const std::string& name, const std::vector<int64_t>& stamps,
                               double gap_factor = 3.0, size_t keep_gaps = 3);

}  // namespace tunnelsam

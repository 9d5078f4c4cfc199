// CSV and EuRoC/ASL readers and writers. Every error names file, line and problem.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <ostream>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/geometry/se3.h"

namespace tunnelsam {

// One data row of a CSV file: its 1-based line number and fields (trimmed).
struct CsvRow {
  int line = 0;
  std::vector<std::string> fields;
};

// Reads a comma-separated file; lines starting with '#' and blank lines are skipped.
// Fails on a missing/unreadable file, or a row whose field count differs from
// expected_fields (if > 0), or a truncated last line (no newline and too few fields).
Status ReadCsv(const std::string& path, int expected_fields, std::vector<CsvRow>* rows);

// Field parsers with file:line context.
Status ParseInt64(const std::string& path, const CsvRow& row, int col, int64_t* out);
Status ParseDouble(const std::string& path, const CsvRow& row, int col, double* out);

struct ImuSample {
  int64_t t_ns = 0;
  Eigen::Vector3d gyro = Eigen::Vector3d::Zero();  // w_RS_S [rad/s]
  Eigen::Vector3d acc = Eigen::Vector3d::Zero();   // a_RS_S [m/s^2], specific force
};

struct StampedFile {
  int64_t t_ns = 0;
  std::string filename;  // as written in data.csv (relative to the data/ folder)
};

// EuRoC ground-truth state (state_groundtruth_estimate0).
struct GroundTruthState {
  int64_t t_ns = 0;
  Pose T_W_B;
  Eigen::Vector3d v_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d bg = Eigen::Vector3d::Zero();
  Eigen::Vector3d ba = Eigen::Vector3d::Zero();
};

// Ground-truth pose at t_ns, interpolated (lerp / slerp) between the bracketing states of a
// time-sorted sequence; false outside its span.
bool InterpolateGroundTruth(const std::vector<GroundTruthState>& gt, int64_t t_ns, Pose* T_W_B);

// EuRoC header lines and row formatters (shared by the file writers and DatasetWriter).
inline constexpr const char* kImuCsvHeader =
    "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
    "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]";
inline constexpr const char* kGroundTruthCsvHeader =
    "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], "
    "q_RS_z [], v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], "
    "b_w_RS_S_x [rad s^-1], b_w_RS_S_y [rad s^-1], b_w_RS_S_z [rad s^-1], "
    "b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], b_a_RS_S_z [m s^-2]";
void WriteImuRow(std::ostream& o, const ImuSample& s);
void WriteGroundTruthRow(std::ostream& o, const GroundTruthState& g);

// Timestamps must be strictly increasing; values finite.
Status ReadImuCsv(const std::string& path, std::vector<ImuSample>* out);
Status WriteImuCsv(const std::string& path, const std::vector<ImuSample>& samples);
// `data_dir` (the folder of the listed files) is checked for each file unless empty.
Status ReadStampedFilesCsv(const std::string& path, const std::string& data_dir,
                           std::vector<StampedFile>* out);
Status WriteStampedFilesCsv(const std::string& path, const std::vector<StampedFile>& files);
Status ReadGroundTruthCsv(const std::string& path, std::vector<GroundTruthState>* out);
Status WriteGroundTruthCsv(const std::string& path, const std::vector<GroundTruthState>& states);

// TUM trajectory: "timestamp[s] tx ty tz qx qy qz qw" per line, '#' comments.
struct StampedPose {
  double t = 0;  // seconds
  Pose T_W_B;
};
// A pose series interpolated (lerp / slerp) at t [s]; false outside its span.
bool InterpolatePose(const std::vector<StampedPose>& series, double t, Pose* out);
Status ReadTum(const std::string& path, std::vector<StampedPose>* out);
Status WriteTum(const std::string& path, const std::vector<StampedPose>& poses);

}  // namespace tunnelsam

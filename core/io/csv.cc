#include "core/io/csv.h"

#include <sys/stat.h>

#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

namespace tunnelsam {
namespace {

std::string Trim(const std::string& s) {
  size_t a = 0, b = s.size();
  while (a < b && std::isspace(static_cast<unsigned char>(s[a]))) ++a;
  while (b > a && std::isspace(static_cast<unsigned char>(s[b - 1]))) --b;
  return s.substr(a, b - a);
}

bool FileExists(const std::string& p) {
  struct stat st;
  return stat(p.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

Status CheckIncreasing(const std::string& path, int line, int64_t prev, int64_t cur,
                       bool have_prev) {
  if (!have_prev) return Status::Ok();
  if (cur == prev) {
    return Status::Error(Where(path, line, "duplicate timestamp " + std::to_string(cur)));
  }
  if (cur < prev) {
    return Status::Error(Where(path, line,
                               "timestamp " + std::to_string(cur) +
                                   " is earlier than the previous " + std::to_string(prev) +
                                   " (timestamps must increase)"));
  }
  return Status::Ok();
}

Status OpenForWrite(const std::string& path, std::ofstream* f) {
  f->open(path);
  if (!*f) return Status::Error(path + ": cannot open for writing");
  f->precision(17);
  return Status::Ok();
}

}  // namespace

Status ReadCsv(const std::string& path, int expected_fields, std::vector<CsvRow>* rows) {
  rows->clear();
  std::ifstream f(path, std::ios::binary);
  if (!f) return Status::Error(path + ": cannot open (missing or unreadable)");
  std::string content((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  std::istringstream in(content);
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const std::string t = Trim(line);
    if (t.empty() || t[0] == '#') continue;
    CsvRow row;
    row.line = n;
    std::string field;
    std::istringstream ls(t);
    while (std::getline(ls, field, ',')) row.fields.push_back(Trim(field));
    if (!t.empty() && t.back() == ',') row.fields.push_back("");
    if (expected_fields > 0 && static_cast<int>(row.fields.size()) != expected_fields) {
      const bool last = in.peek() == EOF;
      const bool truncated = last && !content.empty() && content.back() != '\n';
      return Status::Error(
          Where(path, n,
                "expected " + std::to_string(expected_fields) + " comma-separated fields, got " +
                    std::to_string(row.fields.size()) + (truncated ? " (file truncated?)" : "")));
    }
    rows->push_back(std::move(row));
  }
  return Status::Ok();
}

Status ParseInt64(const std::string& path, const CsvRow& row, int col, int64_t* out) {
  const std::string& s = row.fields.at(col);
  const char* end = s.data() + s.size();
  auto [ptr, ec] = std::from_chars(s.data(), end, *out);
  if (ec != std::errc() || ptr != end) {
    return Status::Error(
        Where(path, row.line,
              "field " + std::to_string(col + 1) + ": expected an integer, got '" + s + "'"));
  }
  return Status::Ok();
}

Status ParseDouble(const std::string& path, const CsvRow& row, int col, double* out) {
  const std::string& s = row.fields.at(col);
  char* end = nullptr;
  errno = 0;
  *out = std::strtod(s.c_str(), &end);
  if (s.empty() || end != s.c_str() + s.size() || errno == ERANGE) {
    return Status::Error(
        Where(path, row.line,
              "field " + std::to_string(col + 1) + ": expected a number, got '" + s + "'"));
  }
  if (!std::isfinite(*out)) {
    return Status::Error(
        Where(path, row.line,
              "field " + std::to_string(col + 1) + ": value is " + s + " (NaN/inf not allowed)"));
  }
  return Status::Ok();
}

Status ReadImuCsv(const std::string& path, std::vector<ImuSample>* out) {
  out->clear();
  std::vector<CsvRow> rows;
  if (Status st = ReadCsv(path, 7, &rows); !st.ok()) return st;
  for (const CsvRow& r : rows) {
    ImuSample s;
    if (Status st = ParseInt64(path, r, 0, &s.t_ns); !st.ok()) return st;
    for (int i = 0; i < 3; ++i) {
      if (Status st = ParseDouble(path, r, 1 + i, &s.gyro[i]); !st.ok()) return st;
      if (Status st = ParseDouble(path, r, 4 + i, &s.acc[i]); !st.ok()) return st;
    }
    if (Status st = CheckIncreasing(path, r.line, out->empty() ? 0 : out->back().t_ns, s.t_ns,
                                    !out->empty());
        !st.ok()) {
      return st;
    }
    out->push_back(s);
  }
  return Status::Ok();
}

void WriteImuRow(std::ostream& o, const ImuSample& s) {
  o << s.t_ns << ',' << s.gyro.x() << ',' << s.gyro.y() << ',' << s.gyro.z() << ',' << s.acc.x()
    << ',' << s.acc.y() << ',' << s.acc.z() << '\n';
}

Status WriteImuCsv(const std::string& path, const std::vector<ImuSample>& samples) {
  std::ofstream f;
  TS_RETURN_IF_ERROR(OpenForWrite(path, &f));
  f << kImuCsvHeader << '\n';
  for (const ImuSample& s : samples) WriteImuRow(f, s);
  return f ? Status::Ok() : Status::Error(path + ": write failed");
}

Status ReadStampedFilesCsv(const std::string& path, const std::string& data_dir,
                           std::vector<StampedFile>* out) {
  out->clear();
  std::vector<CsvRow> rows;
  if (Status st = ReadCsv(path, 2, &rows); !st.ok()) return st;
  for (const CsvRow& r : rows) {
    StampedFile s;
    if (Status st = ParseInt64(path, r, 0, &s.t_ns); !st.ok()) return st;
    s.filename = r.fields[1];
    if (s.filename.empty()) return Status::Error(Where(path, r.line, "empty filename"));
    if (Status st = CheckIncreasing(path, r.line, out->empty() ? 0 : out->back().t_ns, s.t_ns,
                                    !out->empty());
        !st.ok()) {
      return st;
    }
    if (!data_dir.empty() && !FileExists(data_dir + "/" + s.filename)) {
      return Status::Error(
          Where(path, r.line, "listed file " + data_dir + "/" + s.filename + " does not exist"));
    }
    out->push_back(s);
  }
  return Status::Ok();
}

Status WriteStampedFilesCsv(const std::string& path, const std::vector<StampedFile>& files) {
  std::ofstream f;
  if (Status st = OpenForWrite(path, &f); !st.ok()) return st;
  f << "#timestamp [ns],filename\n";
  for (const StampedFile& s : files) f << s.t_ns << ',' << s.filename << '\n';
  return f ? Status::Ok() : Status::Error(path + ": write failed");
}

Status ReadGroundTruthCsv(const std::string& path, std::vector<GroundTruthState>* out) {
  out->clear();
  std::vector<CsvRow> rows;
  if (Status st = ReadCsv(path, 17, &rows); !st.ok()) return st;
  for (const CsvRow& r : rows) {
    GroundTruthState g;
    double v[16];
    if (Status st = ParseInt64(path, r, 0, &g.t_ns); !st.ok()) return st;
    for (int i = 0; i < 16; ++i) {
      if (Status st = ParseDouble(path, r, 1 + i, &v[i]); !st.ok()) return st;
    }
    Eigen::Quaterniond q(v[3], v[4], v[5], v[6]);  // EuRoC: w x y z
    const double n = q.norm();
    if (std::abs(n - 1) > 1e-3) {
      return Status::Error(
          Where(path, r.line, "quaternion norm " + std::to_string(n) + " is not 1"));
    }
    g.T_W_B = Pose(q.normalized(), Eigen::Vector3d(v[0], v[1], v[2]));
    g.v_W = Eigen::Vector3d(v[7], v[8], v[9]);
    g.bg = Eigen::Vector3d(v[10], v[11], v[12]);
    g.ba = Eigen::Vector3d(v[13], v[14], v[15]);
    if (Status st = CheckIncreasing(path, r.line, out->empty() ? 0 : out->back().t_ns, g.t_ns,
                                    !out->empty());
        !st.ok()) {
      return st;
    }
    out->push_back(g);
  }
  return Status::Ok();
}

void WriteGroundTruthRow(std::ostream& o, const GroundTruthState& g) {
  const Eigen::Quaterniond& q = g.T_W_B.q;
  o << g.t_ns << ',' << g.T_W_B.p.x() << ',' << g.T_W_B.p.y() << ',' << g.T_W_B.p.z() << ','
    << q.w() << ',' << q.x() << ',' << q.y() << ',' << q.z() << ',' << g.v_W.x() << ',' << g.v_W.y()
    << ',' << g.v_W.z() << ',' << g.bg.x() << ',' << g.bg.y() << ',' << g.bg.z() << ',' << g.ba.x()
    << ',' << g.ba.y() << ',' << g.ba.z() << '\n';
}

Status WriteGroundTruthCsv(const std::string& path, const std::vector<GroundTruthState>& states) {
  std::ofstream f;
  TS_RETURN_IF_ERROR(OpenForWrite(path, &f));
  f << kGroundTruthCsvHeader << '\n';
  for (const GroundTruthState& g : states) WriteGroundTruthRow(f, g);
  return f ? Status::Ok() : Status::Error(path + ": write failed");
}

Status ReadTum(const std::string& path, std::vector<StampedPose>* out) {
  out->clear();
  std::ifstream f(path);
  if (!f) return Status::Error(path + ": cannot open (missing or unreadable)");
  std::string line;
  int n = 0;
  while (std::getline(f, line)) {
    ++n;
    const std::string t = Trim(line);
    if (t.empty() || t[0] == '#') continue;
    std::istringstream ls(t);
    double v[8];
    for (int i = 0; i < 8; ++i) {
      if (!(ls >> v[i])) {
        return Status::Error(Where(path, n, "expected 8 numbers 'timestamp tx ty tz qx qy qz qw'"));
      }
      if (!std::isfinite(v[i])) return Status::Error(Where(path, n, "NaN/inf value"));
    }
    std::string extra;
    if (ls >> extra) return Status::Error(Where(path, n, "more than 8 values on the line"));
    Eigen::Quaterniond q(v[7], v[4], v[5], v[6]);
    if (std::abs(q.norm() - 1) > 1e-3) {
      return Status::Error(Where(path, n, "quaternion is not unit (order is qx qy qz qw)"));
    }
    if (!out->empty() && v[0] <= out->back().t) {
      return Status::Error(Where(path, n, "timestamps must increase"));
    }
    out->push_back({v[0], Pose(q.normalized(), Eigen::Vector3d(v[1], v[2], v[3]))});
  }
  return Status::Ok();
}

Status WriteTum(const std::string& path, const std::vector<StampedPose>& poses) {
  std::ofstream f;
  if (Status st = OpenForWrite(path, &f); !st.ok()) return st;
  f << "# timestamp tx ty tz qx qy qz qw\n";
  f.precision(12);
  for (const StampedPose& p : poses) {
    char buf[64];
    std::snprintf(buf, sizeof(buf), "%.9f", p.t);
    const Eigen::Quaterniond& q = p.T_W_B.q;
    f << buf << ' ' << p.T_W_B.p.x() << ' ' << p.T_W_B.p.y() << ' ' << p.T_W_B.p.z() << ' ' << q.x()
      << ' ' << q.y() << ' ' << q.z() << ' ' << q.w() << '\n';
  }
  return f ? Status::Ok() : Status::Error(path + ": write failed");
}

namespace {

// Lerp / slerp between the bracketing elements of a time-sorted sequence (`time(e)` and
// `pose(e)` read an element); false outside its span.
template <class T, class Time, class GetTime, class GetPose>
bool InterpolateSorted(const std::vector<T>& v, Time t, GetTime time, GetPose pose, Pose* out) {
  if (v.empty() || t < time(v.front()) || t > time(v.back())) return false;
  const auto it =
      std::lower_bound(v.begin(), v.end(), t, [&](const T& e, Time x) { return time(e) < x; });
  if (time(*it) == t || it == v.begin()) {
    *out = pose(*it);
    return true;
  }
  const T& a = *(it - 1);
  const T& b = *it;
  const double f = double(t - time(a)) / double(time(b) - time(a));
  out->p = (1 - f) * pose(a).p + f * pose(b).p;
  out->q = pose(a).q.slerp(f, pose(b).q).normalized();
  return true;
}

}  // namespace

bool InterpolateGroundTruth(const std::vector<GroundTruthState>& gt, int64_t t, Pose* out) {
  return InterpolateSorted(
      gt, t, [](const GroundTruthState& g) { return g.t_ns; },
      [](const GroundTruthState& g) -> const Pose& { return g.T_W_B; }, out);
}

bool InterpolatePose(const std::vector<StampedPose>& series, double t, Pose* out) {
  return InterpolateSorted(
      series, t, [](const StampedPose& p) { return p.t; },
      [](const StampedPose& p) -> const Pose& { return p.T_W_B; }, out);
}

}  // namespace tunnelsam

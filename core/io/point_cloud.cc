#include "core/io/point_cloud.h"

#include <pcl/PCLPointCloud2.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace tunnelsam {
namespace {

const pcl::PCLPointField* FindField(const pcl::PCLPointCloud2& c, const std::string& name) {
  for (const auto& f : c.fields) {
    if (f.name == name) return &f;
  }
  return nullptr;
}

// Reads one value of any PCL numeric type as double.
double ReadValue(const uint8_t* data, const pcl::PCLPointField& f) {
  switch (f.datatype) {
    case pcl::PCLPointField::INT8: {
      int8_t v;
      std::memcpy(&v, data, 1);
      return v;
    }
    case pcl::PCLPointField::UINT8: {
      uint8_t v;
      std::memcpy(&v, data, 1);
      return v;
    }
    case pcl::PCLPointField::INT16: {
      int16_t v;
      std::memcpy(&v, data, 2);
      return v;
    }
    case pcl::PCLPointField::UINT16: {
      uint16_t v;
      std::memcpy(&v, data, 2);
      return v;
    }
    case pcl::PCLPointField::INT32: {
      int32_t v;
      std::memcpy(&v, data, 4);
      return v;
    }
    case pcl::PCLPointField::UINT32: {
      uint32_t v;
      std::memcpy(&v, data, 4);
      return v;
    }
    case pcl::PCLPointField::FLOAT32: {
      float v;
      std::memcpy(&v, data, 4);
      return v;
    }
    case pcl::PCLPointField::FLOAT64: {
      double v;
      std::memcpy(&v, data, 8);
      return v;
    }
    default:
      return std::nan("");
  }
}

// PCL's PCDReader dereferences invalid memory on some malformed headers (a plain text
// file segfaults it, PCL 1.13), so the header is checked here before PCL reads the file.
Status ValidatePcdHeader(const std::string& path, long long* num_points) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return Status::Error(path + ": cannot open PCD file");
  std::string line;
  size_t nfields = 0;
  long long width = -1, height = 1, points = -1;
  size_t point_step = 0;
  std::vector<int> sizes, counts;
  std::string data;
  int n = 0;
  auto err = [&](const std::string& m) { return Status::Error(Where(path, n, m)); };
  while (data.empty() && std::getline(f, line)) {
    ++n;
    if (n > 64) return err("no DATA line in the first 64 lines (not a PCD file?)");
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    std::string key;
    ls >> key;
    std::vector<std::string> v;
    for (std::string t; ls >> t;) v.push_back(t);
    if (key == "VERSION" || key == "VIEWPOINT") continue;
    if (key == "FIELDS") {
      nfields = v.size();
    } else if (key == "SIZE" || key == "COUNT") {
      std::vector<int>& dst = key == "SIZE" ? sizes : counts;
      for (const auto& t : v) {
        char* e = nullptr;
        const long x = std::strtol(t.c_str(), &e, 10);
        if (*e || x <= 0 || (key == "SIZE" && x != 1 && x != 2 && x != 4 && x != 8)) {
          return err("bad " + key + " entry '" + t + "'");
        }
        dst.push_back(static_cast<int>(x));
      }
    } else if (key == "TYPE") {
      for (const auto& t : v) {
        if (t != "F" && t != "I" && t != "U") return err("bad TYPE entry '" + t + "'");
      }
    } else if (key == "WIDTH" || key == "HEIGHT" || key == "POINTS") {
      char* e = nullptr;
      const long long x = v.size() == 1 ? std::strtoll(v[0].c_str(), &e, 10) : -1;
      if (v.size() != 1 || *e || x < 0) return err("bad " + key + " value");
      (key == "WIDTH" ? width : key == "HEIGHT" ? height : points) = x;
    } else if (key == "DATA") {
      if (v.size() != 1 || (v[0] != "ascii" && v[0] != "binary" && v[0] != "binary_compressed")) {
        return err("DATA must be ascii, binary or binary_compressed");
      }
      data = v[0];
    } else {
      return err("unexpected '" + key.substr(0, 40) + "' in PCD header (not a PCD file?)");
    }
  }
  if (data.empty()) return err("no DATA line (not a PCD file?)");
  if (nfields == 0 || sizes.size() != nfields || (!counts.empty() && counts.size() != nfields)) {
    return err("FIELDS, SIZE, TYPE and COUNT disagree in number of entries");
  }
  if (width < 0) return err("missing WIDTH");
  if (points < 0) points = width * height;
  if (width * height != points) return err("WIDTH x HEIGHT != POINTS");
  for (size_t i = 0; i < nfields; ++i) point_step += sizes[i] * (counts.empty() ? 1 : counts[i]);
  if (data == "binary") {
    const std::streampos start = f.tellg();
    f.seekg(0, std::ios::end);
    const long long avail = static_cast<long long>(f.tellg() - start);
    if (avail < points * static_cast<long long>(point_step)) {
      return Status::Error(path +
                           ": binary PCD data is shorter than POINTS x point size (truncated)");
    }
  }
  *num_points = points;
  return Status::Ok();
}

}  // namespace

Status ReadLidarPcd(const std::string& path, LidarScan* scan, PcdReadReport* report) {
  scan->points.clear();
  if (!std::filesystem::is_regular_file(path)) {
    return Status::Error(path + ": PCD file does not exist");
  }
  long long num_points = 0;
  TS_RETURN_IF_ERROR(ValidatePcdHeader(path, &num_points));
  if (num_points == 0) {  // an empty scan (PCL refuses to read or write those)
    if (report) *report = PcdReadReport{};
    return Status::Ok();
  }
  pcl::PCLPointCloud2 cloud;
  pcl::PCDReader reader;
  Eigen::Vector4f origin;
  Eigen::Quaternionf orientation;
  int version = 0;
  if (reader.read(path, cloud, origin, orientation, version) < 0) {
    return Status::Error(path + ": not a readable PCD file (corrupt header or data)");
  }
  const pcl::PCLPointField* fx = FindField(cloud, "x");
  const pcl::PCLPointField* fy = FindField(cloud, "y");
  const pcl::PCLPointField* fz = FindField(cloud, "z");
  if (!fx || !fy || !fz) return Status::Error(path + ": PCD lacks one of the fields x y z");
  const pcl::PCLPointField* fi = FindField(cloud, "intensity");
  const pcl::PCLPointField* fr = FindField(cloud, "ring");
  const pcl::PCLPointField* ft = FindField(cloud, "t");
  if (!ft) ft = FindField(cloud, "time");
  const size_t n = static_cast<size_t>(cloud.width) * cloud.height;
  if (cloud.data.size() < n * cloud.point_step) {
    return Status::Error(path + ": PCD data shorter than its header says (truncated)");
  }
  PcdReadReport rep;
  rep.total = n;
  rep.has_intensity = fi;
  rep.has_ring = fr;
  rep.has_time = ft;
  scan->points.reserve(n);
  for (size_t i = 0; i < n; ++i) {
    const uint8_t* base = cloud.data.data() + i * cloud.point_step;
    LidarPoint p;
    p.p = Eigen::Vector3f(ReadValue(base + fx->offset, *fx), ReadValue(base + fy->offset, *fy),
                          ReadValue(base + fz->offset, *fz));
    if (!p.p.allFinite()) {
      ++rep.non_finite;
      continue;
    }
    if (fi) p.intensity = static_cast<float>(ReadValue(base + fi->offset, *fi));
    if (fr) p.ring = static_cast<uint16_t>(ReadValue(base + fr->offset, *fr));
    if (ft) p.t = static_cast<float>(ReadValue(base + ft->offset, *ft));
    if (!std::isfinite(p.t)) p.t = 0;
    scan->points.push_back(p);
  }
  if (report) *report = rep;
  return Status::Ok();
}

Status WriteLidarPcd(const std::string& path, const LidarScan& scan) {
  if (scan.points.empty()) {
    // PCL will not write an empty cloud; an empty scan (sensor dropout) is still a scan.
    std::ofstream o(path);
    o << "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z intensity ring t\n"
         "SIZE 4 4 4 4 2 4\nTYPE F F F F U F\nCOUNT 1 1 1 1 1 1\nWIDTH 0\nHEIGHT 1\n"
         "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 0\nDATA ascii\n";
    return o ? Status::Ok() : Status::Error(path + ": cannot write PCD");
  }
  pcl::PCLPointCloud2 cloud;
  const char* names[6] = {"x", "y", "z", "intensity", "ring", "t"};
  const uint8_t types[6] = {pcl::PCLPointField::FLOAT32, pcl::PCLPointField::FLOAT32,
                            pcl::PCLPointField::FLOAT32, pcl::PCLPointField::FLOAT32,
                            pcl::PCLPointField::UINT16,  pcl::PCLPointField::FLOAT32};
  const uint32_t offsets[6] = {0, 4, 8, 12, 16, 18};
  for (int i = 0; i < 6; ++i) {
    pcl::PCLPointField f;
    f.name = names[i];
    f.offset = offsets[i];
    f.datatype = types[i];
    f.count = 1;
    cloud.fields.push_back(f);
  }
  cloud.point_step = 22;
  cloud.width = static_cast<uint32_t>(scan.points.size());
  cloud.height = 1;
  cloud.row_step = cloud.point_step * cloud.width;
  cloud.is_dense = true;
  cloud.data.resize(cloud.row_step);
  for (size_t i = 0; i < scan.points.size(); ++i) {
    uint8_t* b = cloud.data.data() + i * cloud.point_step;
    const LidarPoint& p = scan.points[i];
    std::memcpy(b + 0, p.p.data(), 12);
    std::memcpy(b + 12, &p.intensity, 4);
    std::memcpy(b + 16, &p.ring, 2);
    std::memcpy(b + 18, &p.t, 4);
  }
  pcl::PCDWriter writer;
  if (writer.writeBinary(path, cloud) < 0) return Status::Error(path + ": cannot write PCD");
  return Status::Ok();
}

Status WritePointsPly(const std::string& path, const std::vector<Eigen::Vector3f>& points,
                      const std::vector<Eigen::Matrix<uint8_t, 3, 1>>* colors) {
  std::ofstream o(path);
  if (!o) return Status::Error(path + ": cannot open for writing");
  const bool rgb = colors && colors->size() == points.size();
  o << "ply\nformat ascii 1.0\nelement vertex " << points.size()
    << "\nproperty float x\nproperty float y\nproperty float z\n";
  if (rgb) o << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  o << "end_header\n";
  for (size_t i = 0; i < points.size(); ++i) {
    o << points[i].x() << ' ' << points[i].y() << ' ' << points[i].z();
    if (rgb) {
      o << ' ' << int((*colors)[i][0]) << ' ' << int((*colors)[i][1]) << ' '
        << int((*colors)[i][2]);
    }
    o << '\n';
  }
  return o ? Status::Ok() : Status::Error(path + ": write failed");
}

}  // namespace tunnelsam

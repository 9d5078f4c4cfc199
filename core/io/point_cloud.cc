#include "core/io/point_cloud.h"

#include <pcl/PCLPointCloud2.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>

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
    case pcl::PCLPointField::INT8: { int8_t v; std::memcpy(&v, data, 1); return v; }
    case pcl::PCLPointField::UINT8: { uint8_t v; std::memcpy(&v, data, 1); return v; }
    case pcl::PCLPointField::INT16: { int16_t v; std::memcpy(&v, data, 2); return v; }
    case pcl::PCLPointField::UINT16: { uint16_t v; std::memcpy(&v, data, 2); return v; }
    case pcl::PCLPointField::INT32: { int32_t v; std::memcpy(&v, data, 4); return v; }
    case pcl::PCLPointField::UINT32: { uint32_t v; std::memcpy(&v, data, 4); return v; }
    case pcl::PCLPointField::FLOAT32: { float v; std::memcpy(&v, data, 4); return v; }
    case pcl::PCLPointField::FLOAT64: { double v; std::memcpy(&v, data, 8); return v; }
    default: return std::nan("");
  }
}

}  // namespace

Status ReadLidarPcd(const std::string& path, LidarScan* scan, PcdReadReport* report) {
  scan->points.clear();
  if (!std::filesystem::is_regular_file(path)) {
    return Status::Error(path + ": PCD file does not exist");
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

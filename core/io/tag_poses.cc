#include "core/io/tag_poses.h"

#include <cstdio>
#include <fstream>

#include "core/geometry/so3.h"

namespace tunnelsam {

Status WriteTagPosesYaml(const std::string& path, const std::string& body,
                         const std::vector<TagPose>& tags) {
  std::ofstream o(path);
  if (!o) return Status::Error(path + ": cannot open for writing");
  o.precision(10);
  auto pose = [&](const Pose& T, const std::string& ind, const Eigen::Vector3d& sp,
                  const Eigen::Vector3d& sr) {
    const Eigen::Vector3d r = so3::LogQuat(T.q);
    o << ind << "pose:\n"
      << ind << "  position:\n"
      << ind << "    x: " << T.p.x() << "\n"
      << ind << "    y: " << T.p.y() << "\n"
      << ind << "    z: " << T.p.z() << "\n"
      << ind << "  rotation:\n"
      << ind << "    x: " << r.x() << "\n"
      << ind << "    y: " << r.y() << "\n"
      << ind << "    z: " << r.z() << "\n";
    if (sp.isZero() && sr.isZero()) return;
    o << ind << "  position_noise:\n"
      << ind << "    x: " << sp.x() << "\n"
      << ind << "    y: " << sp.y() << "\n"
      << ind << "    z: " << sp.z() << "\n"
      << ind << "  rotation_noise:\n"
      << ind << "    x: " << sr.x() << "\n"
      << ind << "    y: " << sr.y() << "\n"
      << ind << "    z: " << sr.z() << "\n";
  };
  const Eigen::Vector3d zero = Eigen::Vector3d::Zero();
  o << "bodies:\n - " << body << ":\n     is_static: true\n     type: simple\n";
  pose(Pose(), "     ", zero, zero);
  o << "     tags:\n";
  for (const TagPose& t : tags) {
    o << "       - id: " << t.id << "\n         size: " << t.size << "\n";
    pose(t.T_body_tag, "         ", t.position_sigma, t.rotation_sigma);
  }
  return o ? Status::Ok() : Status::Error(path + ": write failed");
}

Status WriteTagCornersTxt(const std::string& path, const std::vector<TagCornerRecord>& corners) {
  std::ofstream o(path);
  if (!o) return Status::Error(path + ": cannot open for writing");
  char line[160];
  for (const TagCornerRecord& c : corners) {
    const int64_t s = c.t_ns / 1'000'000'000, ns = c.t_ns % 1'000'000'000;
    std::snprintf(line, sizeof line, "%lld.%09lld %d %d %d %.4f %.4f\n", static_cast<long long>(s),
                  static_cast<long long>(ns), c.tag_id, c.camera, c.corner, c.uv.x(), c.uv.y());
    o << line;
  }
  return o ? Status::Ok() : Status::Error(path + ": write failed");
}

}  // namespace tunnelsam

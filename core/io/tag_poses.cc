#include "core/io/tag_poses.h"

#include <cstdio>
#include <fstream>

#include "core/geometry/so3.h"
#include "core/io/tagslam_io.h"

namespace tunnelsam {

Status WriteBodiesYaml(const std::string& path, const std::vector<BodyPoses>& bodies) {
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
  o << "bodies:\n";
  for (const BodyPoses& b : bodies) {
    o << " - " << b.name << ":\n     is_static: " << (b.is_static ? "true" : "false")
      << "\n     type: simple\n";
    if (b.pose) pose(*b.pose, "     ", b.position_sigma, b.rotation_sigma);
    if (b.tags.empty()) continue;
    o << "     tags:\n";
    for (const TagPose& t : b.tags) {
      o << "       - id: " << t.id << "\n         size: " << t.size << "\n";
      pose(t.T_body_tag, "         ", t.position_sigma, t.rotation_sigma);
    }
  }
  return o ? Status::Ok() : Status::Error(path + ": write failed");
}

Status WriteTagPosesYaml(const std::string& path, const std::string& body,
                         const std::vector<TagPose>& tags) {
  BodyPoses b;
  b.name = body;
  b.pose = Pose();
  b.tags = tags;
  return WriteBodiesYaml(path, {b});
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

Status ReadTagMapYaml(const std::string& path, std::map<int, Pose>* tags) {
  TagslamConfig c;
  TS_RETURN_IF_ERROR(ReadTagslamConfig(path, &c));
  for (const TagslamBody& b : c.bodies) {
    const Pose T_map_body = b.pose ? b.pose->T : Pose();
    for (const TagslamTag& t : b.tags) {
      if (t.pose) (*tags)[t.id] = T_map_body * t.pose->T;
    }
  }
  return Status::Ok();
}

}  // namespace tunnelsam

#include "core/io/tag_poses.h"

#include <fstream>

#include "core/geometry/so3.h"

namespace tunnelsam {

Status WriteTagPosesYaml(const std::string& path, const std::string& body,
                         const std::vector<TagPose>& tags) {
  std::ofstream o(path);
  if (!o) return Status::Error(path + ": cannot open for writing");
  o.precision(10);
  auto pose = [&](const Pose& T, const std::string& ind) {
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
  };
  o << "bodies:\n - " << body << ":\n     is_static: true\n     type: simple\n";
  pose(Pose(), "     ");
  o << "     tags:\n";
  for (const TagPose& t : tags) {
    o << "       - id: " << t.id << "\n         size: " << t.size << "\n";
    pose(t.T_body_tag, "         ");
  }
  return o ? Status::Ok() : Status::Error(path + ": write failed");
}

}  // namespace tunnelsam

#include "core/io/ros_bag.h"

#include <bzlib.h>
#include <ros/serialization.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <memory>

namespace tunnelsam {
namespace {

namespace ser = ros::serialization;

// A whole-file bzip2 stream decompressed into `dst`.
Status Bunzip2(const std::string& src, const std::string& dst) {
  FILE* in = std::fopen(src.c_str(), "rb");
  if (!in) return Status::Error(src + ": cannot open");
  std::unique_ptr<FILE, int (*)(FILE*)> in_guard(in, std::fclose);
  FILE* out = std::fopen(dst.c_str(), "wb");
  if (!out) return Status::Error(dst + ": cannot write the decompressed bag");
  std::unique_ptr<FILE, int (*)(FILE*)> out_guard(out, std::fclose);
  int err = BZ_OK;
  BZFILE* bz = BZ2_bzReadOpen(&err, in, 0, 0, nullptr, 0);
  if (err != BZ_OK) return Status::Error(src + ": not a bzip2 file");
  std::vector<char> buf(1 << 16);
  while (err == BZ_OK) {
    const int n = BZ2_bzRead(&err, bz, buf.data(), static_cast<int>(buf.size()));
    if ((err == BZ_OK || err == BZ_STREAM_END) && n > 0) {
      if (std::fwrite(buf.data(), 1, n, out) != static_cast<size_t>(n)) {
        BZ2_bzReadClose(&err, bz);
        return Status::Error(dst + ": write failed");
      }
    }
  }
  const bool ok = err == BZ_STREAM_END;
  BZ2_bzReadClose(&err, bz);
  if (!ok) return Status::Error(src + ": corrupt or truncated bzip2 data");
  return Status::Ok();
}

int64_t Ns(const ros::Time& t) { return static_cast<int64_t>(t.sec) * 1'000'000'000 + t.nsec; }

// std_msgs/Header: seq, stamp, frame_id.
void ReadHeader(ser::IStream& s, int64_t* stamp_ns, std::string* frame_id) {
  uint32_t seq = 0;
  ros::Time stamp;
  s >> seq >> stamp >> *frame_id;
  *stamp_ns = Ns(stamp);
}

Eigen::Vector3d ReadPoint(ser::IStream& s) {
  double x, y, z;
  s >> x >> y >> z;
  return {x, y, z};
}

Pose ReadPose(ser::IStream& s) {  // geometry_msgs/Pose or Transform: point, quaternion
  const Eigen::Vector3d p = ReadPoint(s);
  double x, y, z, w;
  s >> x >> y >> z >> w;
  Eigen::Quaterniond q(w, x, y, z);
  if (q.norm() > 0) q.normalize();
  return Pose(q, p);
}

void ParseTags(ser::IStream& s, BagTagArray* a) {
  ReadHeader(s, &a->stamp_ns, &a->frame_id);
  uint32_t n = 0;
  s >> n;
  for (uint32_t i = 0; i < n; ++i) {
    BagTag t;
    int32_t id, hamming, border, bits;
    s >> id >> t.family >> hamming >> border >> bits;
    t.id = id, t.hamming = hamming, t.border = border, t.bits = bits;
    t.center = ReadPoint(s).head<2>();
    for (int k = 0; k < 4; ++k) t.corners[k] = ReadPoint(s).head<2>();  // Point[4]: no length
    a->tags.push_back(t);
  }
}

void ParseOdometry(ser::IStream& s, BagOdometry* o) {
  ReadHeader(s, &o->stamp_ns, &o->frame_id);
  s >> o->child_frame_id;
  o->pose = ReadPose(s);
  for (int i = 0; i < 36; ++i) s >> o->pose_covariance(i / 6, i % 6);
  for (int i = 0; i < 6; ++i) s >> o->twist[i];
  double twist_cov;
  for (int i = 0; i < 36; ++i) s >> twist_cov;
}

void ParseTf(ser::IStream& s, const std::string& topic, std::vector<BagTransform>* out) {
  uint32_t n = 0;
  s >> n;
  for (uint32_t i = 0; i < n; ++i) {
    BagTransform t;
    t.topic = topic;
    ReadHeader(s, &t.stamp_ns, &t.frame_id);
    s >> t.child_frame_id;
    t.T = ReadPose(s);
    out->push_back(t);
  }
}

}  // namespace

Status ReadRosBag(const std::string& path, BagContents* out) {
  *out = BagContents();
  namespace fs = std::filesystem;
  if (!fs::exists(path)) return Status::Error(path + ": file does not exist");
  std::string bag_path = path;
  std::string tmp;
  if (path.size() > 4 && path.compare(path.size() - 4, 4, ".bz2") == 0) {
    tmp = (fs::temp_directory_path() /
           ("tunnelsam_bag_" + std::to_string(::getpid()) + "_" + fs::path(path).stem().string()))
              .string();
    if (Status st = Bunzip2(path, tmp); !st.ok()) {
      std::error_code ec;
      fs::remove(tmp, ec);
      return st;
    }
    bag_path = tmp;
  }
  struct Cleanup {
    std::string file;
    ~Cleanup() {
      std::error_code ec;
      if (!file.empty()) std::filesystem::remove(file, ec);
    }
  } cleanup{tmp};
  try {
    rosbag::Bag bag;
    bag.open(bag_path, rosbag::bagmode::Read);
    rosbag::View view(bag);
    size_t index = 0;
    std::vector<uint8_t> buf;
    for (const rosbag::MessageInstance& m : view) {
      ++index;
      const std::string& type = m.getDataType();
      const bool tf = type == "tf2_msgs/TFMessage" || type == "tf/tfMessage";  // same layout
      const bool known =
          type == "apriltag_msgs/ApriltagArrayStamped" || type == "nav_msgs/Odometry" || tf;
      if (!known) {
        ++out->skipped_by_type[type];
        continue;
      }
      buf.resize(m.size());
      ser::OStream os(buf.data(), static_cast<uint32_t>(buf.size()));
      m.write(os);
      ser::IStream s(buf.data(), static_cast<uint32_t>(buf.size()));
      try {
        if (type == "apriltag_msgs/ApriltagArrayStamped") {
          BagTagArray a;
          a.topic = m.getTopic();
          a.sequence = static_cast<int64_t>(index);
          ParseTags(s, &a);
          out->tag_arrays.push_back(std::move(a));
        } else if (type == "nav_msgs/Odometry") {
          BagOdometry o;
          o.topic = m.getTopic();
          o.sequence = static_cast<int64_t>(index);
          ParseOdometry(s, &o);
          out->odometry.push_back(std::move(o));
        } else {
          ParseTf(s, m.getTopic(), &out->transforms);
        }
      } catch (const ros::serialization::StreamOverrunException& e) {
        return Status::Error(path + ": message " + std::to_string(index) + " on " + m.getTopic() +
                             " is not a valid " + type + " (" + e.what() + ")");
      }
      if (s.getLength() != 0) {
        return Status::Error(path + ": message " + std::to_string(index) + " on " + m.getTopic() +
                             ": " + std::to_string(s.getLength()) + " bytes left after parsing " +
                             type);
      }
    }
  } catch (const rosbag::BagException& e) {
    return Status::Error(path + ": " + e.what());
  }
  return Status::Ok();
}

}  // namespace tunnelsam

#include "core/io/ros_bag.h"

#include <bzlib.h>
#include <ros/serialization.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <memory>
#include <type_traits>

namespace tunnelsam {
namespace {

namespace ser = ros::serialization;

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

bool KnownType(const std::string& type) {
  return type == "apriltag_msgs/ApriltagArrayStamped" || type == "nav_msgs/Odometry" ||
         type == "tf2_msgs/TFMessage" || type == "tf/tfMessage";
}

// The messages of an (uncompressed) bag file; `path` names it in errors.
Status ReadBagFile(const std::string& path, const std::string& bag_path, BagContents* out) {
  try {
    rosbag::Bag bag;
    bag.open(bag_path, rosbag::bagmode::Read);
    rosbag::View view(bag);
    size_t index = 0;
    std::vector<uint8_t> buf;
    for (const rosbag::MessageInstance& m : view) {
      ++index;
      const std::string& type = m.getDataType();
      if (!KnownType(type)) {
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

// BagContents through a pipe (ReadBagIsolated). One field list per message struct
// (Fields), walked by the packer and the unpacker alike: fixed-size values as their bytes,
// strings and vectors with their lengths.
template <class A>
void Fields(A& a, BagTag& t) {
  a(t.id), a(t.hamming), a(t.border), a(t.bits), a(t.family), a(t.center), a(t.corners);
}
template <class A>
void Fields(A& a, BagTagArray& x) {
  a(x.topic), a(x.frame_id), a(x.stamp_ns), a(x.sequence), a(x.tags);
}
template <class A>
void Fields(A& a, BagOdometry& o) {
  a(o.topic), a(o.frame_id), a(o.child_frame_id), a(o.stamp_ns), a(o.sequence), a(o.pose.p),
      a(o.pose.q.coeffs()), a(o.pose_covariance), a(o.twist);
}
template <class A>
void Fields(A& a, BagTransform& t) {
  a(t.topic), a(t.frame_id), a(t.child_frame_id), a(t.stamp_ns), a(t.T.p), a(t.T.q.coeffs());
}

class Packer {
 public:
  template <typename T>
  void operator()(const T& v) {
    if constexpr (std::is_arithmetic_v<T>) {
      bytes.append(reinterpret_cast<const char*>(&v), sizeof v);
    } else if constexpr (std::is_same_v<T, std::string>) {
      (*this)(static_cast<uint64_t>(v.size()));
      bytes += v;
    } else {  // a fixed-size Eigen matrix
      bytes.append(reinterpret_cast<const char*>(v.data()), sizeof(double) * v.size());
    }
  }
  template <typename T, size_t N>
  void operator()(const std::array<T, N>& a) {
    for (const T& x : a) (*this)(x);
  }
  template <typename T>
  void operator()(std::vector<T>& v) {
    (*this)(static_cast<uint64_t>(v.size()));
    for (T& x : v) Fields(*this, x);
  }
  std::string bytes;
};

class Unpacker {
 public:
  explicit Unpacker(const std::string& b) : b_(b) {}
  template <typename T>
  void operator()(T& v) {
    if constexpr (std::is_arithmetic_v<T>) {
      Copy(&v, sizeof v);
    } else if constexpr (std::is_same_v<T, std::string>) {
      uint64_t n = 0;
      (*this)(n);
      if (!ok_ || b_.size() - at_ < n) {
        ok_ = false;
        return;
      }
      v.assign(b_, at_, n);
      at_ += n;
    } else {  // a fixed-size Eigen matrix (or a Map of one)
      Copy(v.data(), sizeof(double) * v.size());
    }
  }
  template <typename T, size_t N>
  void operator()(std::array<T, N>& a) {
    for (T& x : a) (*this)(x);
  }
  template <typename T>
  void operator()(std::vector<T>& v) {
    uint64_t n = 0;
    (*this)(n);
    if (!ok_ || n > b_.size() - at_) {  // every element takes at least a byte
      ok_ = false;
      return;
    }
    v.resize(n);
    for (T& x : v) Fields(*this, x);
  }
  bool ok() const { return ok_ && at_ == b_.size(); }

 private:
  void Copy(void* to, size_t n) {
    if (!ok_ || b_.size() - at_ < n) {
      ok_ = false;
      return;
    }
    std::memcpy(to, b_.data() + at_, n);
    at_ += n;
  }
  const std::string& b_;
  size_t at_ = 0;
  bool ok_ = true;
};

template <class A>
void Contents(A& a, uint8_t* ok, std::string* message, BagContents* c) {
  a(*ok), a(*message), a(c->tag_arrays), a(c->odometry), a(c->transforms);
}

std::string Pack(const Status& st, BagContents* c) {
  Packer p;
  uint8_t ok = st.ok();
  std::string message = st.message();
  Contents(p, &ok, &message, c);
  p(static_cast<uint64_t>(c->skipped_by_type.size()));
  for (const auto& [type, n] : c->skipped_by_type) p(type), p(n);
  return p.bytes;
}

bool Unpack(const std::string& bytes, Status* st, BagContents* c) {
  Unpacker u(bytes);
  uint8_t ok = 0;
  std::string message;
  Contents(u, &ok, &message, c);
  uint64_t n = 0;
  u(n);
  for (uint64_t i = 0; i < n && n <= bytes.size(); ++i) {
    std::string type;
    int k = 0;
    u(type), u(k);
    c->skipped_by_type[type] = k;
  }
  *st = ok ? Status::Ok() : Status::Error(message);
  return u.ok();
}

// Debian's librosbag_storage trusts a bag's index and chunk headers: one that points outside
// its data makes it read out of bounds (SIGSEGV in Bag::readHeaderFromBuffer, found by
// tests/apps/tags_fuzz_test.cc on a bag with random bytes), and the library offers no check.
// So the bag is read in a forked child that sends the contents back through a pipe; if the
// child dies by a signal (or runs over a minute) the bag is reported corrupt instead of the
// reader crashing its caller. Call from a single-threaded process (the tag commands are);
// where pipe or fork fail the bag is read in this process.
Status ReadBagIsolated(const std::string& path, const std::string& bag_path, BagContents* out) {
  int fds[2];
  if (::pipe(fds) != 0) return ReadBagFile(path, bag_path, out);
  std::fflush(nullptr);
  const pid_t pid = ::fork();
  if (pid < 0) {
    ::close(fds[0]);
    ::close(fds[1]);
    return ReadBagFile(path, bag_path, out);
  }
  if (pid == 0) {
    ::close(fds[0]);
    ::alarm(60);
    BagContents c;
    const Status st = ReadBagFile(path, bag_path, &c);
    const std::string bytes = Pack(st, &c);
    for (size_t at = 0; at < bytes.size();) {
      const ssize_t n = ::write(fds[1], bytes.data() + at, bytes.size() - at);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) ::_exit(1);
      at += static_cast<size_t>(n);
    }
    ::_exit(0);
  }
  ::close(fds[1]);
  std::string bytes;
  std::vector<char> buf(1 << 16);
  for (;;) {
    const ssize_t n = ::read(fds[0], buf.data(), buf.size());
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;
    bytes.append(buf.data(), static_cast<size_t>(n));
  }
  ::close(fds[0]);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) return Status::Error(path + ": lost the process reading the bag");
  }
  if (WIFSIGNALED(status)) {
    return Status::Error(
        path + ": corrupt bag: reading its messages " +
        (WTERMSIG(status) == SIGALRM
             ? std::string("did not finish within a minute")
             : "crashed librosbag_storage (" + std::string(strsignal(WTERMSIG(status))) + ")") +
        "; an index entry or chunk header points outside its data");
  }
  Status st = Status::Ok();
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0 || !Unpack(bytes, &st, out)) {
    *out = BagContents();
    return Status::Error(path + ": the process reading the bag failed");
  }
  return st;
}

}  // namespace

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
  const Status st = ReadBagIsolated(path, bag_path, out);
  if (!st.ok()) *out = BagContents();  // no partial contents with an error
  return st;
}

}  // namespace tunnelsam

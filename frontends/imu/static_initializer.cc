#include "frontends/imu/static_initializer.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "core/common/gravity.h"

namespace tunnelsam {
namespace {

struct Stats {
  Eigen::Vector3d mean_a, mean_g, std_a, std_g;
};

Stats WindowStats(const std::vector<ImuSample>& s, size_t b, size_t e) {
  Eigen::Vector3d sa = Eigen::Vector3d::Zero(), sg = sa, qa = sa, qg = sa;
  for (size_t i = b; i < e; ++i) {
    sa += s[i].acc;
    sg += s[i].gyro;
    qa += s[i].acc.cwiseAbs2();
    qg += s[i].gyro.cwiseAbs2();
  }
  const double n = static_cast<double>(e - b);
  Stats st;
  st.mean_a = sa / n;
  st.mean_g = sg / n;
  st.std_a = (qa / n - st.mean_a.cwiseAbs2()).cwiseMax(0.0).cwiseSqrt();
  st.std_g = (qg / n - st.mean_g.cwiseAbs2()).cwiseMax(0.0).cwiseSqrt();
  return st;
}

bool Still(const Stats& st, const StaticInitConfig& c) {
  return st.std_a.maxCoeff() <= c.max_acc_std && st.std_g.maxCoeff() <= c.max_gyro_std &&
         std::abs(st.mean_a.norm() - kGravity) <= c.max_gravity_error;
}

}  // namespace

bool ImuStillOver(const std::vector<ImuSample>& s, int64_t t0_ns, int64_t t1_ns,
                  const StaticInitConfig& c, const Eigen::Vector3d* gyro_bias, double max_rate) {
  auto at = [](const ImuSample& a, int64_t t) { return a.t_ns < t; };
  const size_t b = std::lower_bound(s.begin(), s.end(), t0_ns, at) - s.begin();
  const size_t e = std::lower_bound(s.begin(), s.end(), t1_ns + 1, at) - s.begin();
  if (s.empty() || s.front().t_ns > t0_ns || s.back().t_ns < t1_ns || e < b + 10) return false;
  const Stats st = WindowStats(s, b, e);
  if (gyro_bias && !((st.mean_g - *gyro_bias).norm() <= max_rate)) return false;
  return Still(st, c);
}

Status FindStaticInit(const std::vector<ImuSample>& s, const StaticInitConfig& c,
                      StaticInitResult* out) {
  std::string why;
  if (!c.IsValid(&why)) return Status::Error(why);
  const int64_t w = static_cast<int64_t>(c.window * 1e9);
  if (s.size() < 2 || s.back().t_ns - s.front().t_ns < w) {
    return Status::Error("static init: IMU stream shorter than one window (" +
                         std::to_string(c.window) + " s)");
  }
  auto still = [&](const Stats& st) { return Still(st, c); };
  size_t e = 0;
  double best_acc_std = 1e300;
  for (size_t b = 0; b < s.size(); ++b) {
    e = std::max(e, b + 1);
    while (e < s.size() && s[e].t_ns - s[b].t_ns < w) ++e;
    if (e >= s.size()) break;
    const Stats st = WindowStats(s, b, e);
    best_acc_std = std::min(best_acc_std, st.std_a.maxCoeff());
    if (!still(st)) continue;
    // Extend while the trailing window is still; then drop the last half window, where
    // the onset of motion already leaks in below the thresholds (OpenVINS keeps the older
    // half of its window for the same reason).
    size_t end = e, tb = b;
    while (end < s.size()) {
      while (s[end].t_ns - s[tb].t_ns >= w) ++tb;
      if (!still(WindowStats(s, tb, end + 1))) break;
      ++end;
    }
    const int64_t t_stop = s[end - 1].t_ns - w / 2;
    while (end > b + 1 && s[end - 1].t_ns > t_stop) --end;
    const Stats f = WindowStats(s, b, end);
    StaticInitResult r;
    r.t_begin_ns = s[b].t_ns;
    r.t_end_ns = s[end - 1].t_ns;
    r.samples = end - b;
    r.mean_acc = f.mean_a;
    r.gyro_bias = f.mean_g;
    r.acc_std = f.std_a;
    r.gyro_std = f.std_g;
    r.gravity_error = f.mean_a.norm() - kGravity;
    // At rest the accelerometer reads R_W_B^T (0, 0, g): R_W_B maps its direction to +z.
    const Eigen::Vector3d a = f.mean_a.normalized();
    r.roll = std::atan2(a.y(), a.z());
    r.pitch = std::atan2(-a.x(), std::hypot(a.y(), a.z()));
    r.q_W_B = Eigen::AngleAxisd(r.pitch, Eigen::Vector3d::UnitY()) *
              Eigen::AngleAxisd(r.roll, Eigen::Vector3d::UnitX());
    *out = r;
    return Status::Ok();
  }
  std::ostringstream os;
  os << "static init: no still window of " << c.window << " s (smallest accelerometer std dev "
     << best_acc_std << " m/s^2 > max_acc_std " << c.max_acc_std << ")";
  return Status::Error(os.str());
}

}  // namespace tunnelsam

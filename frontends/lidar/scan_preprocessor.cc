#include "frontends/lidar/scan_preprocessor.h"

#include <pcl/common/centroid.h>
#include <pcl/common/eigen.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/point_types.h>
#include <pcl/search/kdtree.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <optional>

#include "core/geometry/so3.h"

namespace tunnelsam {
namespace {

constexpr double kNormalMargin = 1.0;  // [m]
// A neighbourhood whose middle eigenvalue is below this fraction of the largest is a line.
constexpr double kMinSpread = 0.05;

// Open-addressing hash table from a voxel key to a cell index (power-of-two size, linear
// probing, Fibonacci hashing). The 27-neighbour moment sums make ~10^5 lookups per scan;
// std::unordered_map's node chasing made them half the preprocessing time (lidar_bench).
class CellTable {
 public:
  explicit CellTable(size_t expected) {
    size_t n = 16;
    shift_ = 60;
    while (n < 2 * expected) {
      n <<= 1;
      --shift_;
    }
    keys_.assign(n, kEmpty);
    values_.assign(n, -1);
    mask_ = n - 1;
  }
  int& FindOrInsert(uint64_t key) {
    size_t i = Slot(key);
    while (keys_[i] != kEmpty && keys_[i] != key) i = (i + 1) & mask_;
    keys_[i] = key;
    return values_[i];
  }
  int Find(uint64_t key) const {
    for (size_t i = Slot(key); keys_[i] != kEmpty; i = (i + 1) & mask_) {
      if (keys_[i] == key) return values_[i];
    }
    return -1;
  }

 private:
  static constexpr uint64_t kEmpty = ~uint64_t(0);
  // The top bits of the product: its low bits depend only on the key's low bits (z and
  // part of y), so they put every cell of a line along x into one probe chain.
  size_t Slot(uint64_t key) const { return (key * 0x9E3779B97F4A7C15ull) >> shift_; }
  std::vector<uint64_t> keys_;
  std::vector<int> values_;
  size_t mask_ = 0;
  int shift_ = 60;
};

// Hash key of an integer cell (21 bits per axis: +-2^20 cells).
uint64_t CellKey(int64_t x, int64_t y, int64_t z) {
  return (uint64_t(x + (1 << 20)) << 42) | (uint64_t(y + (1 << 20)) << 21) |
         uint64_t(z + (1 << 20));
}

// Cell index by integer coordinates for the normals' moment grid. A tube's scan spans ~3x10^5
// feature cells in its bounding box: there a dense array is used (one load per neighbour,
// the x neighbours adjacent; the 27-neighbour probes of CellTable were the hottest loop of
// the odometry, `perf`); a scan whose box is larger (open space, far returns) hashes.
// Find accepts coordinates up to kPad cells outside [lo, hi].
class CellIndex {
 public:
  static constexpr int kPad = 2;  // the 5x5x5 reach
  CellIndex(const Eigen::Vector3i& lo, const Eigen::Vector3i& hi, size_t expected)
      : lo_(lo.array() - kPad) {
    const Eigen::Vector3i n = (hi - lo).array() + 1 + 2 * kPad;
    const double volume = double(n.x()) * n.y() * n.z();
    if ((hi.array() >= lo.array()).all() &&
        volume <= std::min(double(1 << 23), std::max(double(1 << 18), 64.0 * expected))) {
      nx_ = n.x();
      nxy_ = int64_t(n.x()) * n.y();
      dense_.assign(static_cast<size_t>(volume), -1);
    } else {
      table_.emplace(expected);
    }
  }
  int& FindOrInsert(const Eigen::Vector3i& c) {
    if (table_) return table_->FindOrInsert(CellKey(c.x(), c.y(), c.z()));
    return dense_[Offset(c)];
  }
  int Find(const Eigen::Vector3i& c) const {
    if (table_) return table_->Find(CellKey(c.x(), c.y(), c.z()));
    return dense_[Offset(c)];
  }

 private:
  size_t Offset(const Eigen::Vector3i& c) const {
    return static_cast<size_t>((c.x() - lo_.x()) + nx_ * (c.y() - lo_.y()) +
                               nxy_ * (c.z() - lo_.z()));
  }
  Eigen::Vector3i lo_;
  std::vector<int> dense_;
  std::optional<CellTable> table_;  // when the box is too large for dense_
  int64_t nx_ = 0, nxy_ = 0;
};

// LidarPreprocessConfig::near_min_points: the returns within near_range whose voxel (the
// cells pcl::VoxelGrid forms, floor(p / leaf)) holds fewer than the limit are removed from
// cloud. PCL's VoxelGrid has a minimum count per voxel, but one for the whole cloud.
void DropSparseNearVoxels(const LidarPreprocessConfig& c, pcl::PointCloud<pcl::PointXYZ>* cloud,
                          PreprocessStats* st) {
  const float r2 = static_cast<float>(c.near_range * c.near_range);
  std::vector<int> voxel_of(cloud->size(), -1);  // -1: not near
  std::vector<int> counts;
  CellTable index(cloud->size());
  for (size_t i = 0; i < cloud->size(); ++i) {
    const Eigen::Vector3f p = (*cloud)[i].getVector3fMap();
    if (p.squaredNorm() >= r2) continue;
    const Eigen::Vector3f v = (p / static_cast<float>(c.voxel)).array().floor();
    int& slot = index.FindOrInsert(CellKey(int64_t(v.x()), int64_t(v.y()), int64_t(v.z())));
    if (slot < 0) {
      slot = static_cast<int>(counts.size());
      counts.push_back(0);
    }
    ++counts[slot];
    voxel_of[i] = slot;
  }
  // The count of a typical near return's voxel (7 / 4 for the simulated VLP-16 at rest on
  // the floor / flying); the limit stays below it, so a sparser scanner (2 deg azimuth steps:
  // 1-2) keeps every voxel.
  std::vector<int> seen;
  for (int v : voxel_of) {
    if (v >= 0) seen.push_back(counts[v]);
  }
  if (seen.empty()) return;
  std::nth_element(seen.begin(), seen.begin() + seen.size() / 2, seen.end());
  const int limit = std::min(c.near_min_points, seen[seen.size() / 2] - 1);
  if (limit <= 1) return;
  size_t kept = 0;
  for (size_t i = 0; i < cloud->size(); ++i) {
    if (voxel_of[i] >= 0 && counts[voxel_of[i]] < limit) {
      ++st->sparse_near;
      continue;
    }
    (*cloud)[kept++] = (*cloud)[i];
  }
  cloud->resize(kept);
}

double Ms(std::chrono::steady_clock::time_point a) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - a).count();
}

}  // namespace

void ScanMotion::At(double t, Eigen::Matrix3d* R, Eigen::Vector3d* p) const {
  if (steps.size() < 2) {
    *R = so3::Exp<double>(omega_L * t);
    *p = v_L * t;
    return;
  }
  // The step pair around t (the first or last pair outside them: extrapolated).
  size_t i = std::upper_bound(steps.begin(), steps.end(), t,
                              [](double x, const ScanMotionStep& s) { return x < s.t; }) -
             steps.begin();
  i = std::clamp<size_t>(i, 1, steps.size() - 1);
  const ScanMotionStep& a = steps[i - 1];
  const ScanMotionStep& b = steps[i];
  const double f = b.t > a.t ? (t - a.t) / (b.t - a.t) : 0.0;     // (a caller's duplicate stamps)
  const Eigen::Vector3d w = so3::LogQuat(a.q.conjugate() * b.q);  // body-frame rotation a -> b
  *R = a.q.toRotationMatrix() * so3::Exp<double>(w * f);
  *p = a.p + f * (b.p - a.p);
}

Eigen::Matrix3d LidarPointCovariance(const Eigen::Vector3d& p, const LidarCalibration& c) {
  const double r = p.norm();
  if (!(r > 1e-9)) return Eigen::Matrix3d::Identity() * c.range_noise_sigma * c.range_noise_sigma;
  const Eigen::Vector3d er = p / r;
  Eigen::Vector3d eaz(-p.y(), p.x(), 0);
  if (eaz.norm() < 1e-12) eaz = Eigen::Vector3d::UnitY();
  eaz.normalize();
  const Eigen::Vector3d eel = er.cross(eaz);
  const double sa = r * c.angular_noise_sigmas.x(), se = r * c.angular_noise_sigmas.y();
  return c.range_noise_sigma * c.range_noise_sigma * er * er.transpose() +
         sa * sa * eaz * eaz.transpose() + se * se * eel * eel.transpose();
}

float NormalSigma(float var_along_normal, float smallest, float middle, int k) {
  // First-order propagation of eq. 6.11/6.16 for noise along the normal: the tilt about the
  // in-plane axis e_m is sum_j ((p_j - mu).e_m) noise_j / (k (lambda_m - lambda_0)), of
  // variance sigma^2 lambda_m / (k (lambda_m - lambda_0)^2); e_1 (middle) is the worse axis.
  const float gap = std::max(middle - smallest, 1e-12f);
  return std::sqrt(std::max(var_along_normal, 1e-12f) * middle / (k * gap * gap));
}

Status PreprocessScan(const LidarScan& scan, const LidarCalibration& calib,
                      const LidarPreprocessConfig& c, const ScanMotion* motion,
                      ProcessedScan* out) {
  std::string why;
  if (!c.IsValid(&why)) return Status::Error(why);
  ProcessedScan res;
  res.t_ns = scan.t_ns;
  PreprocessStats& st = res.stats;
  st.input = scan.points.size();
  auto t0 = std::chrono::steady_clock::now();
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  cloud->reserve(scan.points.size());
  const bool deskew = c.deskew && motion;
  // A firing's points share one stamp (94 % of consecutive points on the simulated VLP-16):
  // its rotation is computed once.
  double t_rot = std::numeric_limits<double>::quiet_NaN();
  Eigen::Matrix3d R_t = Eigen::Matrix3d::Identity();
  Eigen::Vector3d p_t = Eigen::Vector3d::Zero();
  for (const LidarPoint& lp : scan.points) {
    if (!lp.p.allFinite() || !std::isfinite(lp.t)) {
      ++st.non_finite;
      continue;
    }
    const double r = lp.p.norm();
    if (r < 1e-6) {
      ++st.zero;  // "no return" encoded as the origin by some drivers
      continue;
    }
    // Keep a margin beyond max_range for the normals: points at the trim boundary would
    // otherwise get one-sided neighbourhoods and tilted normals (they bias the axis).
    if (r < c.min_range || r > c.max_range + kNormalMargin) {
      ++st.out_of_range;
      continue;
    }
    Eigen::Vector3d p = lp.p.cast<double>();
    if (deskew) {
      const double t = lp.t;
      if (!(t == t_rot)) {
        motion->At(t, &R_t, &p_t);
        t_rot = t;
      }
      p = R_t * p + p_t;
    }
    cloud->push_back(pcl::PointXYZ(static_cast<float>(p.x()), static_cast<float>(p.y()),
                                   static_cast<float>(p.z())));
  }
  st.ms_deskew = Ms(t0);
  if (cloud->empty()) {
    *out = std::move(res);
    return Status::Ok();
  }
  t0 = std::chrono::steady_clock::now();
  if (c.near_range > 0 && c.near_min_points > 1) DropSparseNearVoxels(c, cloud.get(), &st);
  pcl::PointCloud<pcl::PointXYZ>::Ptr filtered(new pcl::PointCloud<pcl::PointXYZ>);
  pcl::VoxelGrid<pcl::PointXYZ> voxel;
  voxel.setInputCloud(cloud);
  voxel.setLeafSize(c.voxel, c.voxel, c.voxel);
  voxel.filter(*filtered);
  st.after_voxel = filtered->size();
  const size_t n_fine = filtered->size();
  // One output point with its normal from a neighbourhood scatter S (normalised by its k
  // points, mean removed).
  // V, ev: S's eigenvectors and ascending eigenvalues (pcl::eigen33).
  auto emit = [&](const Eigen::Vector3f& pi, const Eigen::Matrix3f& S, const Eigen::Matrix3f& V,
                  const Eigen::Vector3f& ev, int k) {
    const float sum = ev.sum();
    if (!S.allFinite() || !(sum > 0) || !(ev[1] > 0)) {
      ++st.no_normal;
      return;
    }
    ProcessedPoint q;
    q.p = pi;
    q.n = V.col(0).normalized();
    if (q.n.dot(pi) > 0) q.n = -q.n;  // towards the sensor
    q.curvature = ev[0] / sum;
    q.cov = LidarPointCovariance(pi.cast<double>(), calib).cast<float>();
    q.normal_sigma = NormalSigma(q.n.dot(q.cov * q.n), ev[0], ev[1], k);
    res.points.push_back(q);
  };
  if (c.normal_method == "grid" || calib.rings <= 1) {
    // Moment grid: count, sum and outer-product sum of the fine points per feature voxel;
    // a feature point is its voxel's centroid, its normal the PCA of the 3x3x3 voxels
    // around it (5x5x5 if those hold fewer than grid_min_points). PCL has this only for
    // organised clouds (IntegralImageNormalEstimation); for voxelised scans it is ~3x
    // faster than the kNN queries (lidar_bench) at the same knot accuracy (fit-scans), but
    // its fixed blocks give worse normals at long range (see normal_method).
    const double fv = std::max(c.feature_voxel, c.voxel);
    struct Moments {
      int n = 0;
      Eigen::Vector3d s = Eigen::Vector3d::Zero();
      Eigen::Matrix3d ss = Eigen::Matrix3d::Zero();
    };
    std::vector<Eigen::Vector3i> cell_coord(n_fine);
    Eigen::Vector3i lo = Eigen::Vector3i::Constant(std::numeric_limits<int>::max());
    Eigen::Vector3i hi = Eigen::Vector3i::Constant(std::numeric_limits<int>::min());
    for (size_t i = 0; i < n_fine; ++i) {
      const pcl::PointXYZ& fp = filtered->points[i];
      const Eigen::Vector3d q(fp.x, fp.y, fp.z);
      cell_coord[i] = (q / fv).array().floor().cast<int>();
      lo = lo.cwiseMin(cell_coord[i]);
      hi = hi.cwiseMax(cell_coord[i]);
    }
    CellIndex cell_of(lo, hi, n_fine);
    std::vector<Moments> cells;
    std::vector<Eigen::Vector3i> coords;
    for (size_t i = 0; i < n_fine; ++i) {
      const pcl::PointXYZ& fp = filtered->points[i];
      const Eigen::Vector3d q(fp.x, fp.y, fp.z);
      const Eigen::Vector3i& ci = cell_coord[i];
      int& slot = cell_of.FindOrInsert(ci);
      if (slot < 0) {
        slot = static_cast<int>(cells.size());
        cells.emplace_back();
        coords.push_back(ci);
      }
      Moments& m = cells[slot];
      ++m.n;
      m.s += q;
      m.ss.noalias() += q * q.transpose();
    }
    st.ms_voxel = Ms(t0);
    t0 = std::chrono::steady_clock::now();
    res.points.reserve(cells.size());
    for (size_t ci = 0; ci < cells.size(); ++ci) {
      const Eigen::Vector3f pi = (cells[ci].s / cells[ci].n).cast<float>();
      if (pi.norm() > c.max_range) {
        ++st.out_of_range;  // only there to support its neighbours' normals
        continue;
      }
      if (calib.rings <= 1) {
        // Planar scanner: the neighbours of a point are collinear, there is no surface
        // normal. The points still make cylinder residuals against the map.
        ProcessedPoint q;
        q.p = pi;
        q.has_normal = false;
        q.cov = LidarPointCovariance(pi.cast<double>(), calib).cast<float>();
        res.points.push_back(q);
        continue;
      }
      Moments sum;
      Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
      Eigen::Matrix3f V;
      Eigen::Vector3f ev;  // ascending
      for (int reach = 1; reach <= 2; ++reach) {
        sum = Moments();
        const Eigen::Vector3i& o = coords[ci];
        for (int dx = -reach; dx <= reach; ++dx) {
          for (int dy = -reach; dy <= reach; ++dy) {
            for (int dz = -reach; dz <= reach; ++dz) {
              const int cell = cell_of.Find(Eigen::Vector3i(o.x() + dx, o.y() + dy, o.z() + dz));
              if (cell < 0) continue;
              const Moments& m = cells[cell];
              sum.n += m.n;
              sum.s += m.s;
              sum.ss += m.ss;
            }
          }
        }
        if (sum.n < 3) continue;
        const Eigen::Vector3d mean = sum.s / sum.n;
        S = sum.ss / sum.n - mean * mean.transpose();
        // Widen when the block holds too few points or only one ring (a line: its normal
        // is free to spin about the ring), which kNN avoids by reaching further.
        if (sum.n < c.grid_min_points) continue;
        // With the vectors: the block's decomposition is then not repeated for its normal.
        pcl::eigen33(Eigen::Matrix3f(S.cast<float>()), V, ev);
        if (ev[1] >= kMinSpread * ev[2]) break;
      }
      if (sum.n < 3) {
        ++st.no_normal;
        continue;
      }
      const Eigen::Matrix3f Sf = S.cast<float>();
      if (sum.n < c.grid_min_points) pcl::eigen33(Sf, V, ev);  // not decomposed above
      emit(pi, Sf, V, ev, sum.n);
    }
  } else {
    // kNN: normals at the points of a coarser feature voxel grid, each from its k nearest
    // neighbours in the fine cloud (PCL kd-tree and covariance, as pcl::NormalEstimation
    // does; looped here because the normal sigma needs all three eigenvalues).
    pcl::PointCloud<pcl::PointXYZ>::Ptr features = filtered;
    if (c.feature_voxel > c.voxel) {
      features.reset(new pcl::PointCloud<pcl::PointXYZ>);
      pcl::VoxelGrid<pcl::PointXYZ> coarse;
      coarse.setInputCloud(filtered);
      coarse.setLeafSize(c.feature_voxel, c.feature_voxel, c.feature_voxel);
      coarse.filter(*features);
    }
    st.ms_voxel = Ms(t0);
    t0 = std::chrono::steady_clock::now();
    res.points.reserve(features->size());
    if (n_fine > static_cast<size_t>(c.normal_k)) {
      pcl::search::KdTree<pcl::PointXYZ> tree(false);  // unsorted results are enough
      tree.setInputCloud(filtered);
      std::vector<int> idx(c.normal_k);
      std::vector<float> d2(c.normal_k);
      for (const pcl::PointXYZ& fp : features->points) {
        const Eigen::Vector3f pi = fp.getVector3fMap();
        if (pi.norm() > c.max_range) {
          ++st.out_of_range;
          continue;
        }
        Eigen::Matrix3f S;
        Eigen::Vector4f mean;
        if (tree.nearestKSearch(fp, c.normal_k, idx, d2) < 3 ||
            pcl::computeMeanAndCovarianceMatrix(*filtered, idx, S, mean) < 3) {
          ++st.no_normal;
          continue;
        }
        Eigen::Matrix3f V;
        Eigen::Vector3f ev;
        pcl::eigen33(S, V, ev);
        emit(pi, S, V, ev, static_cast<int>(idx.size()));
      }
    } else {
      st.no_normal += features->size();
    }
  }
  st.ms_normals = Ms(t0);
  *out = std::move(res);
  return Status::Ok();
}

}  // namespace tunnelsam

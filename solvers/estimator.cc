#include "solvers/estimator.h"

#include <ceres/ceres.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>

#include "core/common/gravity.h"
#include "core/geometry/so3.h"
#include "factors/knot_slide_prior.h"
#include "factors/vector_prior_factor.h"
#include "factors/wall_plane_factor.h"
#include "frontends/tags/tag_view_pose.h"
#include "solvers/marginal_covariance.h"
#include "solvers/marginalizer.h"

namespace tunnelsam {

namespace {

double Ms(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}
using Clock = std::chrono::steady_clock;

ceres::Problem::Options ProblemOptions() {
  ceres::Problem::Options po;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  po.enable_fast_removal = false;
  return po;
}

// The sums of the accelerometer and gyro samples within [t0, t1] of a time-ordered IMU
// stream; returns how many there are.
int SumImu(const std::vector<ImuSample>& imu, int64_t t0_ns, int64_t t1_ns, Eigen::Vector3d* acc,
           Eigen::Vector3d* gyro) {
  acc->setZero();
  gyro->setZero();
  int n = 0;
  auto it = std::lower_bound(imu.begin(), imu.end(), t0_ns,
                             [](const ImuSample& s, int64_t t) { return s.t_ns < t; });
  for (; it != imu.end() && it->t_ns <= t1_ns; ++it, ++n) {
    *acc += it->acc;
    *gyro += it->gyro;
  }
  return n;
}

// The ids of a store map's entries whose block (`block(state)`) the prior holds.
template <class Map, class Block>
std::set<int> IdsInPrior(const std::vector<double*>& prior_blocks, const Map& states, Block block) {
  const std::set<double*> blocks(prior_blocks.begin(), prior_blocks.end());
  std::set<int> ids;
  for (const auto& [id, st] : states) {
    if (blocks.count(block(*st))) ids.insert(id);
  }
  return ids;
}

// The batch's knot prior: only its slide along the spine (KnotSlidePrior).
ceres::CostFunction* KnotPrior(const Knot& k, double sigma) {
  return new KnotSlidePrior(k.r, k.t, sigma);
}

}  // namespace

bool WindowConfig::IsValid(std::string* why) const {
  if (keyframes < 2 || max_span < 0 || max_iterations < 1 || max_solve_time <= 0 || rounds < 1 ||
      !(max_initial_trust_region > 0) || !(max_trust_region >= 0) || max_points_per_scan < 1 ||
      observability_every < 0 || !(reassociate_tolerance >= 0) || !(fit_chord >= 0) ||
      (trust_region_strategy != "levenberg_marquardt" && trust_region_strategy != "dogleg") ||
      !(init_velocity_sigma > 0) || !(init_acc_bias_sigma > 0) || !(init_gyro_bias_sigma >= 0) ||
      !(knot_prior_sigma > 0) || !(zupt_window > 0) || !(zupt_sigma > 0) || !(zupt_max_speed > 0) ||
      !(zupt_max_rate >= 0) || !(zupt_max_accel >= 0) ||
      !(min_knot_inlier_fraction >= 0 && min_knot_inlier_fraction <= 1) || max_restarts < 0 ||
      max_blind_keyframes < 0 || !(restart_axial_sigma > 0) || !(restart_cross_sigma > 0) ||
      !(restart_roll_sigma > 0) || !(restart_axis_sigma > 0) || !(restart_velocity_sigma > 0) ||
      !(restart_max_accel > 0)) {
    if (why) {
      *why =
          "window: keyframes >= 2, rounds/max_iterations/max_points_per_scan >= 1, "
          "max_solve_time, max_initial_trust_region, sigmas and restart_max_accel > 0, "
          "max_span >= 0, reassociate_tolerance, fit_chord, zupt_max_rate and zupt_max_accel "
          ">= 0, trust_region_strategy levenberg_marquardt or dogleg, max_trust_region >= 0, "
          "min_knot_inlier_fraction in [0, 1], max_restarts, max_blind_keyframes >= 0";
    }
    return false;
  }
  return true;
}

bool BatchConfig::IsValid(std::string* why) const {
  if (rounds < 1 || max_iterations < 1 || covariance_every < 0 || !(knot_prior_sigma > 0) ||
      !(first_loss_scale > 0)) {
    if (why) {
      *why =
          "batch: rounds, max_iterations >= 1, covariance_every >= 0, knot_prior_sigma and "
          "first_loss_scale > 0";
    }
    return false;
  }
  return true;
}

bool EstimatorTagsConfig::IsValid(std::string* why) const {
  if (!(size > 0) || !(pixel_noise > 0) || !(min_area_px >= 0) ||
      !(init_min_viewing_angle_deg >= 0) || !(init_ambiguity_angle_deg >= 0) ||
      !(init_max_ambiguity_ratio >= 0) || !(max_error_px >= 0) || !(marginalise_min_area_px >= 0) ||
      marginalise_min_keyframes < -1 || (revisit != "constant" && revisit != "fresh") ||
      map_min_tags < 1 || map_min_views < 1 || !(map_min_spread >= 0)) {
    if (why) {
      *why =
          "tunnel_tags: size and pixel_noise > 0; min_area_px, max_error_px, "
          "marginalise_min_area_px and the init gates >= 0; marginalise_min_keyframes >= -1; "
          "revisit fresh | constant; map_min_tags, map_min_views >= 1, map_min_spread >= 0";
    }
    return false;
  }
  return true;
}

// A tag detection waiting in, or attached to, a keyframe: corners in the camera model's
// convention, and the IMU's motion from the keyframe to the image (null: same time).
struct Estimator::TagObservation {
  int tag = 0, cam = 0;
  int64_t t_ns = 0;  // IMU clock
  std::array<Eigen::Vector2d, 4> uv;
  double area = 0;  // [px^2]
  std::shared_ptr<ImuPreintegration> pim;
};

struct Estimator::Keyframe {
  KeyframeState state;
  std::vector<ScanPoint> points;
  std::vector<PointAssociation> assoc;
  // What `assoc` was computed at (AssociateWindow keeps it while nothing moved more than
  // window.reassociate_tolerance): the pose, the chain's end ids, the used knots' positions.
  Pose assoc_T;
  int assoc_front = 0, assoc_back = -1;
  std::vector<std::pair<int, Eigen::Vector3d>> assoc_knots;
  std::unique_ptr<ImuPreintegration> pim;  // from the previous keyframe (null for the first)
  Pose T_realtime;
  bool first = false;  // carries the initial priors
  // A restart's re-localised keyframe (no IMU factor from the one before): its priors.
  struct RestartPrior {
    Pose T;
    Matrix6d S;  // PosePriorFactor's sqrt information
    Eigen::Vector3d v = Eigen::Vector3d::Zero();
    double sigma_v = 1;
    ImuBias bias;
  };
  std::optional<RestartPrior> restart;
  // > 0: restarted after an IMU dropout of this long since the previous keyframe, to which
  // only the bias random walk links it (its bias then has no prior of its own).
  double gap_dt = 0;
  bool still = false;  // the IMU was still around it: zero velocity
  std::optional<Eigen::Matrix<double, 6, 6>> covariance;
  std::optional<Eigen::Matrix<double, 6, 1>> local;  // in the map when it left the window
  std::vector<TagObservation> tags;
  struct WallObservation {
    int wall = 0;            // store id
    WallScanStatistic scan;  // all its inliers in this scan
  };
  std::vector<WallObservation> walls;
};

Estimator::Estimator(const EstimatorConfig& config, const ImuCalibration& imu,
                     const LidarCalibration& lidar)
    : config_(config), imu_calib_(imu), lidar_calib_(lidar), map_(config.map) {
  config_.knots.chord = config_.window.fit_chord > 0 ? config_.window.fit_chord : config_.map.chord;
  noise_.acc_noise = imu.accelerometer_noise_density;
  noise_.gyro_noise = imu.gyroscope_noise_density;
  noise_.acc_walk = std::max(1e-6, imu.accelerometer_random_walk);
  noise_.gyro_walk = std::max(1e-7, imu.gyroscope_random_walk);
  T_B_L_ = lidar.T_lidar_imu.Inverse();
  builder_ = std::make_unique<FactorBuilder>(config_.factors, noise_, T_B_L_, config_.map);
}

Estimator::~Estimator() = default;

Status Estimator::AddImu(const ImuSample& s) {
  // A held sample stamped ahead of its successor, which follows the sample before it: the
  // held stamp was the outlier (a corrupt line), else every later sample would be refused.
  if (imu_held_ && s.t_ns <= imu_held_->t_ns && !imu_.empty() && s.t_ns > imu_.back().t_ns) {
    spdlog::warn("IMU sample at {} ns is stamped ahead of its successor ({} ns); not used",
                 imu_held_->t_ns, s.t_ns);
    imu_held_.reset();
  }
  const ImuSample* last = imu_held_ ? &*imu_held_ : (imu_.empty() ? nullptr : &imu_.back());
  if (last && s.t_ns <= last->t_ns) {
    return Status::Error("IMU sample at " + std::to_string(s.t_ns) +
                         " ns is not after the previous one (" + std::to_string(last->t_ns) +
                         " ns); not used");
  }
  if (!s.acc.allFinite() || !s.gyro.allFinite()) {
    return Status::Error("IMU sample at " + std::to_string(s.t_ns) + " ns is not finite; not used");
  }
  if (!(s.gyro.lpNorm<Eigen::Infinity>() <= config_.imu.max_gyro) ||
      !(s.acc.lpNorm<Eigen::Infinity>() <= config_.imu.max_accel)) {
    return Status::Error(fmt::format(
        "IMU sample at {} ns is beyond imu.max_gyro / max_accel (gyro {:.3g} rad/s, acc {:.3g} "
        "m/s^2); not used",
        s.t_ns, s.gyro.lpNorm<Eigen::Infinity>(), s.acc.lpNorm<Eigen::Infinity>()));
  }
  if (config_.imu.spike_gyro <= 0 && config_.imu.spike_accel <= 0) {
    UseImu(s);
    return Status::Ok();
  }
  // The held sample is judged by its neighbours now that the next one is here.
  if (imu_held_) {
    const ImuSample h = *imu_held_;
    if (!imu_.empty() && IsImuSpike(imu_.back(), h, s)) {
      ++imu_spikes_;
      spdlog::warn(
          "IMU sample at {} ns is a spike (gyro {:.3g} rad/s, acc {:.3g} m/s^2 from its "
          "neighbours' mean; imu.spike_gyro / spike_accel); not used",
          h.t_ns, (h.gyro - 0.5 * (imu_.back().gyro + s.gyro)).lpNorm<Eigen::Infinity>(),
          (h.acc - 0.5 * (imu_.back().acc + s.acc)).lpNorm<Eigen::Infinity>());
    } else {
      UseImu(h);
    }
  }
  imu_held_ = s;
  return Status::Ok();
}

bool Estimator::IsImuSpike(const ImuSample& prev, const ImuSample& h, const ImuSample& next) const {
  const int64_t max_dt = static_cast<int64_t>(config_.imu.max_gap * 1e9);
  if (h.t_ns - prev.t_ns > max_dt || next.t_ns - h.t_ns > max_dt) return false;  // a dropout
  auto spike = [](const Eigen::Vector3d& a, const Eigen::Vector3d& x, const Eigen::Vector3d& b,
                  double limit) {
    return limit > 0 && (x - 0.5 * (a + b)).lpNorm<Eigen::Infinity>() > limit &&
           (b - a).lpNorm<Eigen::Infinity>() < 0.5 * limit;
  };
  return spike(prev.gyro, h.gyro, next.gyro, config_.imu.spike_gyro) ||
         spike(prev.acc, h.acc, next.acc, config_.imu.spike_accel);
}

void Estimator::UseImu(const ImuSample& s) {
  imu_.push_back(s);
  ProcessPending();
  // Keep the IMU from one second before the window on (the batch keeps its own copies).
  if (!window_.empty() && imu_.size() > 4000) {
    const int64_t keep = window_.front()->state.t_ns - 1'000'000'000;
    auto it = std::lower_bound(imu_.begin(), imu_.end(), keep,
                               [](const ImuSample& a, int64_t t) { return a.t_ns < t; });
    if (it - imu_.begin() > 2000) imu_.erase(imu_.begin(), it);
  }
}

void Estimator::ProcessPending() {
  if (imu_.empty()) return;
  const int64_t sweep = static_cast<int64_t>(1e9 / std::max(1.0, lidar_calib_.rate));
  while (!pending_.empty() && pending_.front().t_ns + sweep <= imu_.back().t_ns) {
    ScanReport rep;
    rep.t_ns = pending_.front().t_ns;
    const auto t0 = Clock::now();
    if (Status st = ProcessScan(pending_.front(), &rep); !st.ok()) {
      rep.skipped = st.message();
      rep.keyframe = false;
    }
    rep.total_ms = Ms(t0, Clock::now());
    if (!rep.skipped.empty()) spdlog::debug("scan at {} ns skipped: {}", rep.t_ns, rep.skipped);
    reports_.push_back(std::move(rep));
    processed_scan_t_ = pending_.front().t_ns;
    pending_.pop_front();
  }
}

Status Estimator::AddLidarScan(const LidarScan& scan) {
  if (scan.t_ns <= last_scan_t_) {
    // Scans stamped far ahead of the IMU (a corrupt header) would make every later scan out
    // of order: waiting ones more than kMaxScanLead ahead of the newest IMU sample and after
    // this scan are dropped, if this scan then follows the rest.
    constexpr int64_t kMaxScanLead = 1'000'000'000;
    const int64_t imu_t = imu_held_ ? imu_held_->t_ns : (imu_.empty() ? -1 : imu_.back().t_ns);
    size_t ahead = 0;
    while (ahead < pending_.size()) {
      const LidarScan& p = pending_[pending_.size() - 1 - ahead];
      if (p.t_ns < scan.t_ns || imu_t < 0 || p.t_ns - imu_t <= kMaxScanLead) break;
      ++ahead;
    }
    const int64_t before =
        ahead < pending_.size() ? pending_[pending_.size() - 1 - ahead].t_ns : processed_scan_t_;
    if (ahead == 0 || scan.t_ns <= before) {
      return Status::Error("lidar scan at " + std::to_string(scan.t_ns) +
                           " ns is not after the previous one; not used");
    }
    for (; ahead > 0; --ahead) {
      spdlog::warn(
          "lidar scan at {} ns is stamped {:.3f} s ahead of the IMU and of its successor ({} "
          "ns); dropped",
          pending_.back().t_ns, (pending_.back().t_ns - imu_t) * 1e-9, scan.t_ns);
      pending_.pop_back();
    }
  }
  last_scan_t_ = scan.t_ns;
  pending_.push_back(scan);
  ProcessPending();
  return Status::Ok();
}

Status Estimator::SetCameras(const std::vector<CameraCalibration>& cameras) {
  if (!cameras_.empty()) return Status::Error("SetCameras: the cameras are already set");
  std::vector<Pose> T_B_C;
  for (size_t i = 0; i < cameras.size(); ++i) {
    if (!cameras[i].T_cam_imu) {
      return Status::Error("SetCameras: camera " + std::to_string(i) + " (" + cameras[i].name +
                           ") has no T_cam_imu");
    }
    T_B_C.push_back(cameras[i].T_cam_imu->Inverse());
  }
  std::string why;
  if (!config_.tags.IsValid(&why)) return Status::Error(why);
  if (!config_.tag_detector.IsValid(&why)) return Status::Error(why);
  TS_RETURN_IF_ERROR(TagDetector::Create(config_.tag_detector, &detector_));
  cameras_ = cameras;
  T_B_C_ = T_B_C;
  last_image_t_.assign(cameras.size(), INT64_MIN);
  return Status::Ok();
}

Status Estimator::AddTagDetections(int cam, int64_t t_ns,
                                   const std::vector<TagDetection>& detections) {
  if (cam < 0 || cam >= static_cast<int>(cameras_.size())) {
    return Status::Error("tag detections of unknown camera " + std::to_string(cam) +
                         " (SetCameras gave " + std::to_string(cameras_.size()) + ")");
  }
  if (t_ns <= last_image_t_[cam]) {
    return Status::Error("image of camera " + std::to_string(cam) + " at " + std::to_string(t_ns) +
                         " ns is not after the previous one; not used");
  }
  last_image_t_[cam] = t_ns;
  TagFrame f;
  f.cam = cam;
  f.t_ns = t_ns + static_cast<int64_t>(std::llround(cameras_[cam].timeshift_cam_imu * 1e9));
  for (const TagDetection& d : detections) {
    bool finite = true;
    for (const Eigen::Vector2d& c : d.corners) finite = finite && c.allFinite();
    if (!finite || d.id < 0) {
      return Status::Error("tag detection " + std::to_string(d.id) + " of camera " +
                           std::to_string(cam) + " at " + std::to_string(t_ns) +
                           " ns: invalid id or non-finite corners; image not used");
    }
    if (d.area < config_.tags.min_area_px) continue;
    TagDetection m = d;
    for (Eigen::Vector2d& c : m.corners) c -= Eigen::Vector2d(0.5, 0.5);  // libapriltag -> model
    f.detections.push_back(m);
  }
  if (f.detections.empty()) return Status::Ok();
  // Frames are attached in IMU-time order; cameras may interleave slightly out of order.
  auto it = std::upper_bound(tag_frames_.begin(), tag_frames_.end(), f.t_ns,
                             [](int64_t t, const TagFrame& a) { return t < a.t_ns; });
  tag_frames_.insert(it, std::move(f));
  // Before the first keyframe nothing can use them: keep two seconds.
  if (!initialised_) {
    while (tag_frames_.size() > 1 &&
           tag_frames_.back().t_ns - tag_frames_.front().t_ns > 2'000'000'000) {
      tag_frames_.pop_front();
    }
  }
  return Status::Ok();
}

Status Estimator::AddImage(int cam, int64_t t_ns, const GrayImage& image, int* detections) {
  if (detections) *detections = 0;
  if (!detector_) return Status::Error("AddImage before SetCameras");
  if (cam < 0 || cam >= static_cast<int>(cameras_.size())) {
    return Status::Error("image of unknown camera " + std::to_string(cam));
  }
  if (t_ns <= last_image_t_[cam]) {
    return Status::Error("image of camera " + std::to_string(cam) + " at " + std::to_string(t_ns) +
                         " ns is not after the previous one; not used");
  }
  GreyImageView view;
  view.width = image.width;
  view.height = image.height;
  view.stride = image.width;
  view.data = image.data.data();
  std::vector<TagDetection> dets;
  TS_RETURN_IF_ERROR(detector_->Detect(view, &dets));
  if (detections) *detections = static_cast<int>(dets.size());
  return AddTagDetections(cam, t_ns, dets);
}

Pose Estimator::CameraInBody(const Keyframe& kf, const TagObservation& obs) const {
  if (!obs.pim) return T_B_C_[obs.cam];
  const Pose T_W_Bk = kf.state.T_W_B();
  const NavState x = obs.pim->Predict({T_W_Bk, kf.state.v_W()}, kf.state.Bias());
  return T_W_Bk.Inverse() * x.T_W_B * T_B_C_[obs.cam];
}

void Estimator::AttachTagFrames(int64_t t_end, ScanReport* rep) {
  TagViewGates gates;
  gates.min_viewing_angle_deg = config_.tags.init_min_viewing_angle_deg;
  gates.ambiguity = config_.tags.init_max_ambiguity_ratio > 0;
  gates.ambiguity_angle_deg = config_.tags.init_ambiguity_angle_deg;
  gates.max_ambiguity_ratio = config_.tags.init_max_ambiguity_ratio;
  while (!tag_frames_.empty() && tag_frames_.front().t_ns < t_end) {
    const TagFrame f = std::move(tag_frames_.front());
    tag_frames_.pop_front();
    Keyframe* kf = nullptr;
    for (auto it = window_.rbegin(); it != window_.rend(); ++it) {
      if ((*it)->state.t_ns <= f.t_ns) {
        kf = it->get();
        break;
      }
    }
    if (!kf) continue;  // before the window (or the first keyframe)
    std::shared_ptr<ImuPreintegration> pim;
    if (f.t_ns > kf->state.t_ns) {
      pim = std::make_shared<ImuPreintegration>(noise_, kf->state.Bias(), config_.imu);
      if (Status st = pim->IntegrateInterval(imu_, kf->state.t_ns, f.t_ns); !st.ok()) {
        spdlog::warn("tag frame of camera {} at {} ns dropped: {}", f.cam, f.t_ns, st.message());
        continue;
      }
    }
    const CameraModel& model = cameras_[f.cam].model;
    for (const TagDetection& d : f.detections) {
      TagObservation o;
      o.tag = d.id;
      o.cam = f.cam;
      o.t_ns = f.t_ns;
      o.uv = d.corners;
      o.area = d.area;
      o.pim = pim;
      const bool revisit =
          frozen_tags_.count(d.id) && config_.tags.revisit == "fresh" && !MapTag(d.id);
      if (!store_.tag(d.id) || revisit) {
        TagViewPose view;
        if (!EstimateTagViewPose(model, config_.tags.size, d.corners, &view).ok() ||
            !FailedGate(view, gates).empty()) {
          continue;  // not a good first view: wait for a better one
        }
        const Pose T_W_tag = kf->state.T_W_B() * CameraInBody(*kf, o) * view.T_cam_tag;
        if (revisit) {
          store_.tag(d.id)->Set(T_W_tag);
          frozen_tags_.erase(d.id);
          tag_keyframes_[d.id] = 0;  // a fresh single-view pose again
        } else {
          if (!store_.AddTag(d.id, config_.tags.size, T_W_tag, nullptr).ok()) continue;
          ++rep->tags_added;
        }
        spdlog::debug("tag {} {} at ({:.2f}, {:.2f}, {:.2f})", d.id,
                      revisit ? "re-initialised (revisit)" : "initialised", T_W_tag.p.x(),
                      T_W_tag.p.y(), T_W_tag.p.z());
      }
      const bool first_in_kf = std::none_of(kf->tags.begin(), kf->tags.end(),
                                            [&](const TagObservation& x) { return x.tag == d.id; });
      if (first_in_kf) ++tag_keyframes_[d.id];
      if (first_in_kf && !T_W_M_ && tag_map_.count(d.id)) ++map_views_;
      kf->tags.push_back(std::move(o));
      ++rep->tag_observations;
    }
  }
}

int Estimator::AddTagFactors(FactorSink* sink, Keyframe* kf,
                             const std::function<bool(const TagObservation&)>& use) {
  int n = 0;
  for (const TagObservation& o : kf->tags) {
    TagState* tag = store_.tag(o.tag);
    if (!tag || (use && !use(o))) continue;
    n +=
        builder_->AddTagCorners(sink, &kf->state, tag, &cameras_[o.cam].model, CameraInBody(*kf, o),
                                o.uv, config_.tags.pixel_noise, config_.tags.max_error_px);
  }
  return n;
}

Status Estimator::SetTagMap(std::map<int, Pose> T_M_tag) {
  if (!window_.empty() || !store_.tags().empty()) {
    return Status::Error("SetTagMap after the estimator started");
  }
  for (const auto& [id, T] : T_M_tag) {
    if (!T.p.allFinite() || !T.q.coeffs().allFinite()) {
      return Status::Error("tag map: tag " + std::to_string(id) + " has a non-finite pose");
    }
  }
  tag_map_ = std::move(T_M_tag);
  return Status::Ok();
}

void Estimator::MaybeRegisterTagMap() {
  if (tag_map_.empty() || T_W_M_ || map_views_ < config_.tags.map_min_views) return;
  // The centres of the map tags seen so far, as estimated, against the map (gravity known:
  // yaw and translation); their spread sets the yaw's accuracy.
  std::vector<Eigen::Vector3d> w, m;
  double spread = 0;
  for (const auto& [id, ts] : store_.tags()) {
    auto it = tag_map_.find(id);
    if (it == tag_map_.end()) continue;
    for (const Eigen::Vector3d& q : m) spread = std::max(spread, (q - it->second.p).norm());
    w.push_back(ts->T_W_tag().p);
    m.push_back(it->second.p);
  }
  const int tags = static_cast<int>(w.size());
  if (tags < config_.tags.map_min_tags || spread < config_.tags.map_min_spread) return;
  const Pose T_M_W = AlignFourDof(w, m);
  double sq = 0;
  for (size_t i = 0; i < w.size(); ++i) sq += (T_M_W * w[i] - m[i]).squaredNorm();
  T_W_M_ = T_M_W.Inverse();
  map_registered_t_ns_ = window_.empty() ? 0 : window_.back()->state.t_ns;
  for (const auto& [id, T] : tag_map_) {
    const Pose T_W_tag = *T_W_M_ * T;
    if (TagState* ts = store_.tag(id)) {
      ts->Set(T_W_tag);
    } else if (!store_.AddTag(id, config_.tags.size, T_W_tag, nullptr).ok()) {
      continue;
    }
    frozen_tags_.insert(id);
  }
  spdlog::info(
      "tag map registered at {:.2f} s from {} tags {:.1f} m apart ({} keyframe views): residual "
      "RMS {:.3f} m; its {} tags are now fixed",
      map_registered_t_ns_ * 1e-9, tags, spread, map_views_, std::sqrt(sq / w.size()),
      tag_map_.size());
}

std::set<int> Estimator::PriorTagIds() const {
  return IdsInPrior(prior_blocks_, store_.tags(), [](auto& st) { return st.pose; });
}

std::set<int> Estimator::PriorWallIds() const {
  return IdsInPrior(prior_blocks_, store_.walls(), [](auto& st) { return st.block; });
}

int Estimator::AttachWalls(const ProcessedScan& scan, const KnotFitResult& fit, const Pose& T_W_L,
                           Keyframe* kf) {
  std::vector<EndWall> found;
  if (Status st = DetectEndWalls(scan, fit, config_.walls, &found); !st.ok()) {
    spdlog::warn("end walls: {}", st.message());
    return 0;
  }
  int residuals = 0;
  for (const EndWall& w : found) {
    Keyframe::WallObservation o;
    std::vector<ScanPoint> points;
    for (int i : w.inliers) {
      points.push_back({scan.points[i].p.cast<double>(), scan.points[i].cov.cast<double>()});
    }
    o.scan = builder_->WallStatistic(points, w.n, config_.walls.flatness);
    if (o.scan.points == 0) continue;  // no usable sigma: not a measurement
    const Eigen::Vector3d n_W = T_W_L.q * w.n;
    const double d_W = w.d + n_W.dot(T_W_L.p);
    // The known wall this is (the predicted pose's axial drift stays well inside
    // match_distance over the few seconds a gate is in view), else a new one.
    int id = -1;
    double best = config_.walls.match_distance;
    for (const auto& [wid, ws] : store_.walls()) {
      const double off = std::abs(ws->n().dot(T_W_L * w.centroid) - ws->d());
      if (ws->n().dot(n_W) >= std::cos(config_.walls.match_angle_deg * M_PI / 180) && off < best) {
        best = off;
        id = wid;
      }
    }
    if (id < 0) {
      id = store_.walls().empty() ? 0 : store_.walls().rbegin()->first + 1;
      if (!store_.AddWall(id, n_W, d_W, nullptr).ok()) continue;
      spdlog::info("end wall {} at {:.2f} s: {} points, {:.1f} m ahead of the sensor", id,
                   kf->state.t_ns * 1e-9, w.inliers.size(), -w.d);
    }
    o.wall = id;
    residuals += o.scan.points;
    kf->walls.push_back(o);
  }
  return residuals;
}

int Estimator::AddWallFactors(FactorSink* sink, Keyframe* kf) {
  if (!config_.factors.wall.enabled) return 0;
  int n = 0;
  for (const auto& o : kf->walls) {
    if (WallState* w = store_.wall(o.wall)) {
      n += builder_->AddWallScan(sink, &kf->state, w, o.scan);
    }
  }
  return n;
}

std::vector<Estimator::Wall> Estimator::Walls() const {
  std::map<int, int> seen;
  auto count = [&](const Keyframe& kf) {
    for (const auto& o : kf.walls) ++seen[o.wall];
  };
  for (const auto& kf : history_) count(*kf);
  for (const auto& kf : window_) count(*kf);
  std::vector<Wall> out;
  for (const auto& [id, ws] : store_.walls()) {
    out.push_back({id, ws->n(), ws->d(), seen[id]});
  }
  return out;
}

std::vector<TagPose> Estimator::Tags() const {
  std::vector<TagPose> out;
  for (const auto& [id, ts] : store_.tags()) {
    TagPose t;
    t.id = id;
    t.size = ts->size;
    t.T_body_tag = ts->T_W_tag();
    if (auto c = tag_covariance_.find(id); c != tag_covariance_.end()) {
      t.rotation_sigma = c->second.diagonal().head<3>().cwiseSqrt();
      t.position_sigma = c->second.diagonal().tail<3>().cwiseSqrt();
    }
    out.push_back(t);
  }
  return out;
}

std::map<int, Eigen::Matrix<double, 6, 6>> Estimator::TagCovariances() const {
  return tag_covariance_;
}

std::map<int, int> Estimator::TagKeyframeCounts() const {
  std::map<int, int> n;
  auto count = [&](const Keyframe& kf) {
    std::set<int> ids;
    for (const TagObservation& o : kf.tags) ids.insert(o.tag);
    for (int id : ids) ++n[id];
  };
  for (const auto& kf : history_) count(*kf);
  for (const auto& kf : window_) count(*kf);
  return n;
}

void Estimator::Flush() {
  if (imu_held_) {  // the last sample has no successor to be judged by: used
    const ImuSample h = *imu_held_;
    imu_held_.reset();
    UseImu(h);
  }
  while (!pending_.empty()) {
    ScanReport rep;
    rep.t_ns = pending_.front().t_ns;
    rep.skipped = "the IMU stream ends before the sweep does";
    spdlog::warn("scan at {} ns skipped: {}", rep.t_ns, rep.skipped);
    reports_.push_back(std::move(rep));
    processed_scan_t_ = pending_.front().t_ns;
    pending_.pop_front();
  }
}

std::vector<ScanReport> Estimator::TakeReports() {
  std::vector<ScanReport> out;
  out.swap(reports_);
  return out;
}

Status Estimator::Predict(const Keyframe& from, int64_t t_ns, NavState* out,
                          ImuPreintegration* pim) const {
  *pim = ImuPreintegration(noise_, from.state.Bias(), config_.imu);
  TS_RETURN_IF_ERROR(pim->IntegrateInterval(imu_, from.state.t_ns, t_ns));
  *out = pim->Predict({from.state.T_W_B(), from.state.v_W()}, from.state.Bias());
  return Status::Ok();
}

bool Estimator::SpecificForceIsGravity(int64_t t0_ns, int64_t t1_ns, const Pose& T_W_B,
                                       const ImuBias& bias) const {
  const double limit = config_.window.zupt_max_accel;
  if (!(limit > 0)) return true;
  Eigen::Vector3d sum, gyro;
  const int n = SumImu(imu_, t0_ns, t1_ns, &sum, &gyro);
  if (n == 0) return false;
  const Eigen::Vector3d expected = T_W_B.q.inverse() * Eigen::Vector3d(0, 0, kGravity) + bias.acc;
  return (sum / n - expected).norm() <= limit;
}

Status Estimator::Initialise(int64_t t_ns) {
  std::vector<ImuSample> upto;
  for (const ImuSample& s : imu_) {
    if (s.t_ns > t_ns) break;
    upto.push_back(s);
  }
  StaticInitResult init;
  if (Status st = FindStaticInit(upto, config_.static_init, &init); !st.ok()) {
    return Status::Error("not initialised yet (" + st.message() + ")");
  }
  auto kf = std::make_unique<Keyframe>();
  kf->first = true;
  ImuBias b;
  b.gyro = init.gyro_bias;
  NavState x{Pose(init.q_W_B, Eigen::Vector3d::Zero()), Eigen::Vector3d::Zero()};
  rest_dR_.setIdentity();
  if (t_ns > init.t_end_ns) {  // the robot may have moved since: predict with the IMU
    ImuPreintegration pim(noise_, b, config_.imu);
    TS_RETURN_IF_ERROR(pim.IntegrateInterval(imu_, init.t_end_ns, t_ns));
    x = pim.Predict(x, b);
    rest_dR_ = pim.delta_R();
  }
  // The still interval's mean specific force as a measurement of the first keyframe's tilt
  // and accelerometer bias together (RestGravityFactor): white noise averaged over the
  // interval, the bias walk between the interval's mean and the keyframe (variance
  // sigma_ba^2 (T / 3 + lag) for a random walk).
  const double T = 1e-9 * static_cast<double>(init.t_end_ns - init.t_begin_ns);
  const double lag = 1e-9 * static_cast<double>(std::max<int64_t>(0, t_ns - init.t_end_ns));
  rest_f_ = init.mean_acc;
  // The gyro bias prior: the interval's mean rate measured it (same two terms), unless the
  // configuration fixes it.
  rest_gyro_sigma_ = config_.window.init_gyro_bias_sigma;
  if (!(rest_gyro_sigma_ > 0)) {
    rest_gyro_sigma_ = T > 0 ? std::sqrt(noise_.gyro_noise * noise_.gyro_noise / T +
                                         noise_.gyro_walk * noise_.gyro_walk * (T / 3 + lag))
                             : 2e-3;
  }
  rest_sigma_ = T > 0 ? std::sqrt(noise_.acc_noise * noise_.acc_noise / T +
                                  noise_.acc_walk * noise_.acc_walk * (T / 3 + lag))
                      : 0.0;
  kf->state.t_ns = t_ns;
  kf->state.SetPose(x.T_W_B);
  kf->state.SetVelocity(x.v_W);
  kf->state.SetBias(b);
  T0_ = x.T_W_B;
  v0_ = x.v_W;
  b0_ = b;
  window_.push_back(std::move(kf));
  initialised_ = true;
  spdlog::info("initialised at {:.3f} s: roll {:.2f} deg, pitch {:.2f} deg, gyro bias {:.4f} rad/s",
               t_ns * 1e-9, init.roll * 180 / M_PI, init.pitch * 180 / M_PI, init.gyro_bias.norm());
  return Status::Ok();
}

void Estimator::AddKnotsFromMap() {
  for (int id = map_.front_id(); id <= map_.back_id() && !map_.empty(); ++id) {
    if (store_.knot(id)) continue;
    if (store_.AddKnot(id, map_.knot(id), nullptr).ok()) {
      knot_priors_[id] = map_.knot(id);  // its slide prior at its placement
      knot_initial_[id] = map_.knot(id);
    }
  }
}

Status Estimator::ProcessScan(const LidarScan& scan, ScanReport* rep) {
  const auto t_start = Clock::now();
  if (!lost_.empty()) return Status::Error(lost_);
  if (scan.points.empty()) return Status::Error("empty scan");
  const double sweep = 1.0 / std::max(1.0, lidar_calib_.rate);
  const int64_t t = scan.t_ns, t_end = t + static_cast<int64_t>(sweep * 1e9);
  // The keyframe's predicted state (or the first keyframe).
  NavState pred;
  std::unique_ptr<ImuPreintegration> pim;
  const bool starting = !initialised_;
  if (starting) {
    TS_RETURN_IF_ERROR(Initialise(t));
    pred = {window_.back()->state.T_W_B(), window_.back()->state.v_W()};
  } else if (!Restarting()) {
    pim = std::make_unique<ImuPreintegration>(noise_, ImuBias(), config_.imu);
    if (Status st = Predict(*window_.back(), t, &pred, pim.get()); !st.ok()) {
      // An IMU dropout longer than the bridge (or no IMU from the last keyframe on): nothing
      // predicts this scan. Restart from it, or end here.
      const std::string why = "no IMU prediction (" + st.message() + ")";
      if (!config_.window.restart || !BeginRestart(t, why, false)) {
        return Status::Error(lost_.empty() ? why : lost_);
      }
    } else if (pim->bridged() > 0) {
      spdlog::warn(
          "scan at {:.3f} s: the IMU prediction bridges {:.3f} s of an IMU dropout (one step "
          "with imu.bridge_accel_sigma / bridge_gyro_sigma; imu.bridge_max_gap {} s)",
          t * 1e-9, pim->bridged(), config_.imu.bridge_max_gap);
    }
  }
  const bool restart = Restarting();
  if (restart) pim.reset();
  const ImuBias bias = restart ? restart_from_->bias : window_.back()->state.Bias();
  // IMU de-skew: the predicted motion of L over the sweep at config_.lidar.deskew_steps
  // evenly spaced times (LIO-SAM and FAST-LIO de-skew each point with the IMU's motion at
  // its own time too), or as one constant twist when 1. A restart has no prediction: the
  // gyro's mean rotation over the sweep only.
  ScanMotion motion;
  if (restart) {
    Eigen::Vector3d acc, gyro;
    if (const int n = SumImu(imu_, t, t_end, &acc, &gyro); n > 0) {
      motion.omega_L = T_B_L_.q.conjugate() * (gyro / n - bias.gyro);
    }
  } else {
    const Pose T_L0_W = (pred.T_W_B * T_B_L_).Inverse();
    const int n = config_.lidar.deskew_steps;
    motion.steps.push_back({});
    for (int k = 1; k <= n; ++k) {
      const int64_t tk = t + (t_end - t) * k / n;
      ImuPreintegration pim_k(noise_, bias, config_.imu);
      if (!pim_k.IntegrateInterval(imu_, t, tk).ok()) {
        motion.steps.clear();  // no IMU over the sweep: no de-skew
        break;
      }
      const Pose d = T_L0_W * (pim_k.Predict(pred, bias).T_W_B * T_B_L_);
      motion.steps.push_back({(tk - t) * 1e-9, d.q, d.p});
    }
    if (n == 1 && !motion.steps.empty()) {  // the constant twist
      motion.v_L = motion.steps.back().p / sweep;
      motion.omega_L = so3::LogQuat(motion.steps.back().q) / sweep;
      motion.steps.clear();
    }
  }
  ProcessedScan processed;
  KnotFitResult fit;
  auto reject = [&](const std::string& why) {
    if (starting) {  // nothing to keep: initialise again at the next scan
      window_.clear();
      initialised_ = false;
    }
    return Status::Error(why);
  };
  if (Status st = PreprocessScan(scan, lidar_calib_, config_.lidar, &motion, &processed);
      !st.ok()) {
    return reject("preprocessing: " + st.message());
  }
  std::optional<Eigen::Vector3d> hint;
  if (map_.size() >= 2 && !restart) {
    const Pose T_W_L = pred.T_W_B * T_B_L_;
    const SpinePoint sp = map_.ClosestPoint(T_W_L.p);
    hint = T_W_L.q.inverse() * sp.tangent;
  }
  if (Status st = FitTunnelKnots(processed, config_.knots, hint ? &*hint : nullptr, &fit);
      !st.ok() || fit.knots.empty()) {
    return reject("no tunnel in the scan (" + (st.ok() ? fit.failure : st.message()) + ")");
  }
  rep->knots_fitted = static_cast<int>(fit.knots.size());
  spdlog::debug("scan at {:.3f} s: {} knots; forward stop: {}; backward stop: {}", t * 1e-9,
                fit.knots.size(), fit.stop_forward, fit.stop_backward);
  {
    std::vector<double> f;
    for (const FittedKnot& k : fit.knots) f.push_back(k.inlier_fraction);
    std::nth_element(f.begin(), f.begin() + f.size() / 2, f.end());
    if (f[f.size() / 2] < config_.window.min_knot_inlier_fraction) {
      rep->not_circular = true;
      return reject(fmt::format(
          "the tunnel in the scan is not circular (median knot inlier fraction {:.2f} < {:.2f})",
          f[f.size() / 2], config_.window.min_knot_inlier_fraction));
    }
  }
  Matrix6d restart_S = Matrix6d::Identity();
  double restart_sigma_v = 1;
  if (restart) {
    if (Status st = Relocalise(fit, t, t_end, &pred, &restart_S, &restart_sigma_v); !st.ok()) {
      return Status::Error("restarting after " + restarts_.back().reason +
                           "; not re-localised on this scan: " + st.message());
    }
  }
  const Pose T_W_L = pred.T_W_B * T_B_L_;
  const int before = static_cast<int>(map_.size());
  MapUpdate upd;
  if (Status st = ExtendMap(fit, T_W_L, config_.map_builder, &map_, &upd); !st.ok()) {
    spdlog::debug("map not extended: {}", st.message());
  }
  if (upd.bridged > 0) {
    spdlog::info(
        "scan at {:.3f} s: the map's end joined to the scan's chain across a gap ({} "
        "of {} new knots)",
        t * 1e-9, upd.bridged, upd.added_back + upd.added_front);
  }
  rep->knots_added = static_cast<int>(map_.size()) - before;
  AddKnotsFromMap();
  if (map_.size() < 2) return reject("no map yet");
  Keyframe* kf = window_.empty() ? nullptr : window_.back().get();
  if (!starting) {
    auto nk = std::make_unique<Keyframe>();
    nk->state.t_ns = t;
    nk->state.SetPose(pred.T_W_B);
    nk->state.SetVelocity(pred.v_W);
    nk->state.SetBias(bias);
    nk->pim = std::move(pim);
    if (restart) {
      nk->restart = Keyframe::RestartPrior{pred.T_W_B, restart_S, pred.v_W, restart_sigma_v, bias};
      if (restart_link_) nk->gap_dt = (t - window_.back()->state.t_ns) * 1e-9;
    }
    window_.push_back(std::move(nk));
    kf = window_.back().get();
  }
  const Eigen::Vector3d gyro_bias = bias.gyro;
  const int64_t still_from = t - static_cast<int64_t>(config_.window.zupt_window * 1e9);
  kf->still = config_.factors.zero_velocity.enabled &&
              pred.v_W.norm() <= config_.window.zupt_max_speed &&
              ImuStillOver(imu_, still_from, t_end, config_.static_init,
                           config_.window.zupt_max_rate > 0 ? &gyro_bias : nullptr,
                           config_.window.zupt_max_rate) &&
              SpecificForceIsGravity(still_from, t_end, pred.T_W_B, bias);
  rep->still = kf->still;
  kf->points = builder_->SelectScanPoints(processed, config_.window.max_points_per_scan,
                                          &fit.labels, &rep->association);
  if (config_.factors.wall.enabled) {
    rep->wall_points = AttachWalls(processed, fit, T_W_L, kf);
    if (!kf->walls.empty()) rep->wall_id = kf->walls.front().wall;
  }
  if (!cameras_.empty()) {
    AttachTagFrames(t_end, rep);
  }
  rep->frontend_ms = Ms(t_start, Clock::now());
  rep->keyframe = true;
  const auto t_solve = Clock::now();
  SolveWindow(rep);
  // ScanReport::fit_offset: the scan's own root knot against the map at the solved pose.
  for (const FittedKnot& k : fit.knots) {
    if (k.index != 0 || starting) continue;
    const SpinePoint sc = map_.ClosestPoint(kf->state.T_W_B() * (T_B_L_ * k.knot.r));
    if (!sc.beyond_end) rep->fit_offset = sc.distance;
  }
  // Failure detection (VINS-Fusion and LIO-SAM have theirs): a body outside the tube its own
  // map describes is no state a robot can be in. It follows an IMU the lidar cannot
  // contradict any more (a 0.5 s spike of 20 m/s^2 threw the prediction 2.5 m sideways, out
  // of the 1.5 m tube, and the window then wrote poses 80 m off) or a window that diverged
  // (a 1.0 s dropout bridged: 1.6 m from the spine 33 s later). Rather
  // than write such poses on, the odometry ends here with a clear error, as after an IMU
  // dropout longer than the bridge; this keyframe is dropped, the ones before it are kept.
  if (!starting) {
    const Eigen::Vector3d p = kf->state.T_W_B().p;
    const SpinePoint sp = map_.ClosestPoint(p);
    blind_keyframes_ = kf->assoc.empty() ? blind_keyframes_ + 1 : 0;
    const int max_blind = config_.window.max_blind_keyframes;
    std::string why;
    if (!sp.beyond_end && sp.radius > 0 && sp.distance > sp.radius) {
      why = fmt::format(
          "the estimate left the tunnel at {:.3f} s (the body {:.2f} m from its map's spine at "
          "s = {:.1f} m, radius {:.2f} m)",
          t * 1e-9, sp.distance, sp.s, sp.radius);
    } else if (max_blind > 0 && blind_keyframes_ >= max_blind) {
      why = fmt::format(
          "the estimate left its map at {:.3f} s (no point of the last {} keyframes on it, "
          "which the IMU alone placed and which are dropped; the body {:.2f} m from its "
          "spine{})",
          t * 1e-9, blind_keyframes_, sp.distance, sp.beyond_end ? ", beyond its end" : "");
    }
    if (!why.empty()) {
      // This keyframe goes; after a blind run the whole run (the older ones from the history).
      const bool blind = max_blind > 0 && blind_keyframes_ >= max_blind;
      for (int n = blind ? blind_keyframes_ : 1; n > 0 && !(window_.empty() && history_.empty());
           --n) {
        if (window_.empty()) {
          store_.RemoveKeyframe(history_.back()->state.t_ns);
          history_.pop_back();
        } else {
          store_.RemoveKeyframe(window_.back()->state.t_ns);
          window_.pop_back();
        }
      }
      blind_keyframes_ = 0;
      if (config_.window.restart_after_loss && BeginRestart(t, why, true)) {
        return Status::Error(why + "; restarting");
      }
      if (!config_.window.restart_after_loss) {
        lost_ = why + ": the odometry ends there, later scans are not used";
        spdlog::error("{}", lost_);
      }
      return Status::Error(lost_);
    }
  }
  if (restart) {
    restarts_.back().relocalised_t_ns = t;
    spdlog::warn(
        "scan at {:.3f} s: re-localised on the map ({:.2f} s after {}); the window goes on "
        "from it",
        t * 1e-9, (t - restarts_.back().lost_t_ns) * 1e-9, restarts_.back().reason);
  }
  kf->T_realtime = kf->state.T_W_B();
  if (const WallState* w = rep->wall_id >= 0 ? store_.wall(rep->wall_id) : nullptr) {
    rep->wall_distance = w->n().dot(kf->T_realtime.p) - w->d();
  }
  rep->solve_ms = Ms(t_solve, Clock::now());
  const auto t_marg = Clock::now();
  Marginalise();
  rep->marginalize_ms = Ms(t_marg, Clock::now());
  rep->map_knots = static_cast<int>(map_.size());
  return Status::Ok();
}

bool Estimator::KeepAssociation(const Keyframe& kf, int front, int back) const {
  const double tol = config_.window.reassociate_tolerance;
  if (!(tol > 0) || kf.assoc_back < kf.assoc_front || front != kf.assoc_front ||
      back != kf.assoc_back) {
    return false;
  }
  // A point at the lidar's range moves by about the rotation times the range.
  const Pose d = kf.assoc_T.Inverse() * kf.state.T_W_B();
  if (d.p.norm() + so3::LogQuat(d.q).norm() * config_.lidar.max_range > tol) return false;
  for (const auto& [id, r] : kf.assoc_knots) {
    const KnotState* k = store_.knot(id);
    if (!k || (k->ToKnot().r - r).norm() > tol) return false;
  }
  return true;
}

void Estimator::AssociateWindow(const KnotChain& chain, int id_offset,
                                ScanAssociationStats* stats) {
  for (size_t i = 0; i < window_.size(); ++i) {
    Keyframe& kf = *window_[i];
    const bool newest = i + 1 == window_.size();
    const int front = chain.front_id() + id_offset, back = chain.back_id() + id_offset;
    if (!newest && KeepAssociation(kf, front, back)) continue;
    ScanAssociationStats st;
    kf.assoc = builder_->Associate(kf.state, kf.points, chain, &st);
    for (PointAssociation& a : kf.assoc) a.segment += id_offset;
    kf.assoc_T = kf.state.T_W_B();
    kf.assoc_front = front;
    kf.assoc_back = back;
    std::vector<int> ids;
    for (const PointAssociation& a : kf.assoc) {
      ids.push_back(a.segment);
      ids.push_back(a.segment + 1);
    }
    std::sort(ids.begin(), ids.end());
    ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
    kf.assoc_knots.clear();
    for (int id : ids) {
      if (const KnotState* k = store_.knot(id)) kf.assoc_knots.emplace_back(id, k->ToKnot().r);
    }
    if (newest && stats) {
      stats->added = st.added;
      stats->beyond_map = st.beyond_map;
      stats->ambiguous = st.ambiguous;
      stats->no_knots = st.no_knots;
    }
  }
}

int Estimator::AddInitialPriors(FactorSink* sink, KeyframeState* first) const {
  return builder_->AddGaugePrior(sink, first, T0_) +
         builder_->AddRestGravity(sink, first, rest_f_, rest_dR_, rest_sigma_) +
         builder_->AddStatePrior(sink, first, v0_, b0_, config_.window.init_velocity_sigma,
                                 config_.window.init_acc_bias_sigma, rest_gyro_sigma_);
}

int Estimator::AddRestartPriors(FactorSink* sink, Keyframe* kf) const {
  if (!kf->restart) return 0;
  const Keyframe::RestartPrior& r = *kf->restart;
  int n = builder_->AddPosePrior(sink, &kf->state, r.T, r.S);
  if (kf->gap_dt > 0) {  // the bias walks on from the keyframe before the dropout
    return n + builder_->AddVelocityPrior(sink, &kf->state, r.v, r.sigma_v);
  }
  return n + builder_->AddStatePrior(sink, &kf->state, r.v, r.bias, r.sigma_v,
                                     config_.window.init_acc_bias_sigma, rest_gyro_sigma_);
}

bool Estimator::BeginRestart(int64_t t_ns, const std::string& reason, bool window_suspect) {
  if (static_cast<int>(restarts_.size()) >= config_.window.max_restarts) {
    lost_ = fmt::format(
        "{}: the odometry ends there, later scans are not used ({} restarts already, "
        "window.max_restarts)",
        reason, restarts_.size());
    spdlog::error("{}", lost_);
    return false;
  }
  // The state to dead-reckon from: the newest keyframe after a dropout. After a loss the
  // window's states followed the fault for as long as the detector took, and so did the
  // keyframes that left the window meanwhile; the newest one at least kSuspectLookback older
  // than the loss is taken (its final solve ended before the fault, unless the detector took
  // longer than that).
  constexpr double kSuspectLookback = 2.0;  // [s]
  const Keyframe* last = nullptr;
  if (window_suspect) {
    const int64_t before = t_ns - static_cast<int64_t>(kSuspectLookback * 1e9);
    for (auto it = history_.rbegin(); it != history_.rend() && !last; ++it) {
      if ((*it)->state.t_ns <= before) last = it->get();
    }
  } else if (!window_.empty()) {
    last = window_.back().get();
  }
  if (restart_from_ && last && last->state.t_ns <= restart_from_->t_ns) last = nullptr;
  if (last) {
    const KeyframeState& st = last->state;
    restart_from_ = LastGood{st.t_ns, {st.T_W_B(), st.v_W()}, st.Bias()};
  }
  if (!restart_from_) {
    lost_ = reason + ": nothing to restart from; the odometry ends there";
    spdlog::error("{}", lost_);
    return false;
  }
  restarts_.push_back({t_ns, 0, reason});
  // After a dropout the window stays: its states are sound, the re-localised keyframe joins
  // it with the bias random walk from the last one (a dropout stops the IMU, not the bias),
  // and the map's knots and their information stay. After a loss its keyframes go to the
  // history as they are (the batch re-solves them), each in the map as it is now, and
  // nothing of the window survives into the new one: its prior holds the faulty states, and
  // every knot and tag is frozen (seen again, each is a fresh variable, as after a revisit).
  restart_link_ = !window_suspect && !window_.empty();
  spdlog::warn("{}: restarting (re-localising the next scans on the map; restart {} of {})", reason,
               restarts_.size(), config_.window.max_restarts);
  if (restart_link_) return true;
  for (auto& kf : window_) {
    if (map_.size() >= 2) {
      const Pose T = kf->state.T_W_B();
      const LocalPosition lp = map_.ToLocal(T.p);
      Eigen::Matrix<double, 6, 1> l;
      l << lp.s, lp.y, lp.z, map_.LocalAttitude(lp.s, T.q.toRotationMatrix());
      kf->local = l;
    }
    history_.push_back(std::move(kf));
  }
  window_.clear();
  prior_.reset();
  prior_blocks_.clear();
  absorbed_pairs_.clear();
  absorbed_triples_.clear();
  for (const auto& [id, k] : store_.knots()) {
    if (frozen_.insert(id).second) knot_priors_.erase(id);
  }
  for (const auto& [id, tg] : store_.tags()) frozen_tags_.insert(id);
  trust_region_ = 0;
  return true;
}

Status Estimator::Relocalise(const KnotFitResult& fit, int64_t t_ns, int64_t t_end_ns, NavState* x,
                             Matrix6d* S_pose, double* sigma_v) const {
  const LastGood& from = *restart_from_;
  // Tilt: the mean specific force over the sweep is gravity when the robot does not
  // accelerate (a multirotor's acceleration tilts it by atan(a / g) against this).
  Eigen::Vector3d f, gyro;
  const int n = SumImu(imu_, t_ns, t_end_ns, &f, &gyro);
  if (n < 3) return Status::Error(fmt::format("{} IMU samples over the sweep", n));
  f = f / n - from.bias.acc;
  if (!(std::abs(f.norm() - kGravity) <= config_.window.restart_max_accel)) {
    return Status::Error(
        fmt::format("the mean specific force over the sweep is {:.2f} m/s^2, not gravity within "
                    "window.restart_max_accel {} m/s^2",
                    f.norm(), config_.window.restart_max_accel));
  }
  const FittedKnot* root = nullptr;
  for (const FittedKnot& k : fit.knots) {
    if (k.index == 0) root = &k;
  }
  if (!root) return Status::Error("the scan's fit has no root knot");
  const WindowConfig& w = config_.window;
  // Dead reckoning along the map: the last keyframe's arc length and axial speed.
  const LocalPosition lp = map_.ToLocal(from.x.T_W_B.p);
  const double dt = std::max(0.0, (t_ns - from.t_ns) * 1e-9);
  const double speed = from.x.v_W.dot(map_.Tangent(map_.ParameterAtArcLength(lp.s)));
  const double s_dr = lp.s + speed * dt;
  const double sigma_dr = w.restart_axial_sigma + w.restart_velocity_sigma * dt;
  const Eigen::Vector3d t_B0 = (T_B_L_.q * root->knot.t).normalized();
  const Eigen::Vector3d up = Eigen::Vector3d::UnitZ(), b1 = f.normalized();
  // The body at arc length s by TRIAD, the tube axis first: the scan's root knot's axis on
  // the map's tangent at s, the plane of the axis and the specific force on that of the
  // tangent and up (the roll about the axis; the specific force's own pitch is an
  // accelerating robot's tilt). In a vertical shaft gravity says nothing about that roll: the
  // last heading's body x axis instead. Across the tube the body's offset from the root knot's
  // axis point. (The axis from the scan's whole chain aligned with the map's spine by
  // Eigen::umeyama instead was no better: on the 1.0 s cruise dropout yaw / pitch 1.0 / 1.0
  // deg off against 1.0 / 0.8 deg.)
  auto spine = [&](double s) {  // beyond the map's ends along its end tangents
    const double u = map_.ParameterAtArcLength(s);
    return Eigen::Vector3d(map_.Position(u) + (s - map_.ArcLength(u)) * map_.Tangent(u));
  };
  // sign: +-1, which way along the map the scan's axis points (0: the way the last heading
  // saw the map's tangent).
  auto place = [&](double s, double sign, Pose* T) {
    const Eigen::Vector3d t_W = map_.Tangent(map_.ParameterAtArcLength(s));
    if (sign == 0) sign = (from.x.T_W_B.q * t_B0).dot(t_W) < 0 ? -1.0 : 1.0;
    const Eigen::Vector3d t_B = sign * t_B0;
    Eigen::Vector3d a2 = t_W.cross(up), b2 = t_B.cross(b1);
    if (a2.norm() < 0.1 || b2.norm() < 0.1) {
      const Eigen::Vector3d x_last = from.x.T_W_B.q * Eigen::Vector3d::UnitX();
      a2 = t_W.cross(x_last);
      b2 = t_B.cross(Eigen::Vector3d::UnitX());
      if (a2.norm() < 0.1 || b2.norm() < 0.1) return false;
    }
    a2.normalize();
    b2.normalize();
    Eigen::Matrix3d A, B;
    A << t_W, a2, t_W.cross(a2);
    B << t_B, b2, t_B.cross(b2);
    const Eigen::Matrix3d R = A * B.transpose();
    Eigen::Vector3d d_W = R * -(T_B_L_ * root->knot.r);
    d_W -= d_W.dot(t_W) * t_W;
    *T = Pose(Eigen::Quaterniond(R).normalized(), spine(s) + d_W);
    return true;
  };
  // Along the map the dead reckoning alone. (A grid posterior over s, the dead reckoning
  // times how well the scan's other knots lie on the map's spine with the body at s, was
  // tried with a gravity-first TRIAD and is not used: the tilt of an accelerating robot's
  // specific force read as inclination and moved a restart at cruise 0.6 m from a dead
  // reckoning that was right to 1 cm; docs/ESTIMATOR.md, "Restarts".)
  const double s = s_dr, sigma_s = sigma_dr;
  if (!place(s, 0, &x->T_W_B)) return Status::Error("no heading to restart from");
  // A robot that turned around during the dropout (at a gate, where a multirotor turns)
  // points the other way than its last heading: then the scan's knots that way lie beyond an
  // end wall the map knows. The heading the other way is taken if it puts two knots fewer
  // there.
  auto beyond_walls = [&](const Pose& T) {
    int n = 0;
    const Eigen::Vector3d inside = map_.Position(0.5 * (map_.front_id() + map_.back_id()));
    for (const auto& [id, wall] : store_.walls()) {
      const double side = wall->n().dot(inside) - wall->d();
      for (const FittedKnot& k : fit.knots) {
        const double d = wall->n().dot(T * (T_B_L_ * k.knot.r)) - wall->d();
        n += d * side < 0 && std::abs(d) > 0.5;
      }
    }
    return n;
  };
  {
    const double heading =
        (from.x.T_W_B.q * t_B0).dot(map_.Tangent(map_.ParameterAtArcLength(s))) < 0 ? -1.0 : 1.0;
    Pose other;
    if (place(s, -heading, &other) && beyond_walls(other) + 2 <= beyond_walls(x->T_W_B)) {
      spdlog::info(
          "re-localisation at {:.3f} s: turned around during the dropout (the last heading "
          "put {} of the scan's knots beyond an end wall)",
          t_ns * 1e-9, beyond_walls(x->T_W_B));
      x->T_W_B = other;
    }
  }
  const double u = map_.ParameterAtArcLength(s);
  const Eigen::Vector3d t_W = map_.Tangent(u);
  x->v_W = speed * t_W;
  const Eigen::Matrix3d F = map_.FrameA(u);  // columns: along, across, up the cross-section
  const Eigen::Vector3d pos_sigma(sigma_s, w.restart_cross_sigma, w.restart_cross_sigma);
  *S_pose = Matrix6d::Zero();
  // PosePriorFactor's rotation error phi is in the body frame, R0 phi in the world's; its
  // sigmas along F's axes: about the tube axis, and of the axis' direction.
  S_pose->topLeftCorner<3, 3>() =
      Eigen::Vector3d(1 / w.restart_roll_sigma, 1 / w.restart_axis_sigma, 1 / w.restart_axis_sigma)
          .asDiagonal() *
      F.transpose() * x->T_W_B.q.toRotationMatrix();
  // PosePriorFactor's translation error is R0^T (p - p0): along F's axes, diag(1/sigma) F^T R0.
  S_pose->bottomRightCorner<3, 3>() =
      pos_sigma.cwiseInverse().asDiagonal() * F.transpose() * x->T_W_B.q.toRotationMatrix();
  // The speed is dead-reckoned too: its error grows with the time lost.
  *sigma_v = w.restart_velocity_sigma * std::max(1.0, dt);
  const Eigen::Vector3d rpy = map_.LocalAttitude(s, x->T_W_B.q.toRotationMatrix()) * 180 / M_PI;
  spdlog::info(
      "re-localised at {:.3f} s: s = {:.2f} m, sigma {:.2f} m (dead-reckoned over {:.2f} s at "
      "{:.2f} m/s), roll / pitch / yaw in G(s) {:.2f} / {:.2f} / {:.2f} deg",
      t_ns * 1e-9, s, sigma_s, dt, speed, rpy.x(), rpy.y(), rpy.z());
  return Status::Ok();
}

std::set<int> Estimator::PriorKnotIds() const {
  return IdsInPrior(prior_blocks_, store_.knots(), [](auto& st) { return st.block; });
}

int Estimator::SyncMapFromStore(std::string* why) {
  // All knots at once: the batch slides runs of knots along straight stretches (the slide its
  // weak prior leaves free), by more than a chord's tolerance relative to a neighbour's old
  // value, and one SetKnot after another then rejected every knot of the run and reset it to
  // the window's value — silently, with the poses kept at the batch's (seed 10 of the 60 s
  // flight: 21 knots at the gate refused, own-map z error 6.6 cm instead of 0.16).
  std::map<int, Knot> next;
  for (const auto& [id, ks] : store_.knots()) {
    if (id >= map_.front_id() && id <= map_.back_id() && !frozen_.count(id)) {
      next[id] = ks->ToKnot();
    }
  }
  const Status all = map_.SetKnots(next);
  if (all.ok()) return 0;
  // Knots that do not make a chain together: keep each move where it fits its neighbours.
  int kept = 0;
  for (const auto& [id, k] : next) {
    if (!map_.SetKnot(id, k).ok()) {
      store_.knot(id)->Set(map_.knot(id));  // an inconsistent update: keep the map's value
      ++kept;
    }
  }
  if (why) *why = all.message();
  return kept;
}

void Estimator::Reactivate(int id) {
  // A frozen knot seen again (a revisit): a fresh variable from its frozen value, with its
  // slide prior and chain factors to active neighbours again. What the window knew about it
  // was marginalised with the keyframes that saw it; using it as a constant instead would
  // pin the robot to a map whose axial placement has drifted (a loop closure the window's
  // linearised prior cannot absorb: it diverged on the 60 s flight). The batch closes the
  // loop properly.
  frozen_.erase(id);
  // The slide prior of a revisited knot stays absolute, at its frozen value: a weak (0.25 m)
  // loop closure to the map of the first pass. Relative to the newest keyframe instead (no
  // axial claim at all) the 12 seeds of the 60 s flight lost on the return: arc-length RMSE
  // mean 39 -> 46 cm (docs/ESTIMATOR.md, "Slide priors relative to the placing keyframe").
  if (KnotState* k = store_.knot(id)) knot_priors_[id] = k->ToKnot();
  for (int a : {id - 1, id}) {
    const int other = a == id ? a + 1 : a;
    if (!frozen_.count(other)) absorbed_pairs_.erase(a);
  }
  for (int a = id - 2; a <= id; ++a) {
    bool active = true;
    for (int k = a; k < a + 3; ++k) active = active && (k == id || !frozen_.count(k));
    if (active) absorbed_triples_.erase(a);
  }
}

void Estimator::SolveWindow(ScanReport* rep) {
  for (int round = 0; round < config_.window.rounds; ++round) {
    const auto ta = Clock::now();
    KnotChain chain(config_.map);
    int offset = 0;
    if (!ChainFromStore(store_, config_.map, &chain, &offset).ok()) return;
    AssociateWindow(chain, offset, &rep->association);
    rep->associate_ms += Ms(ta, Clock::now());
    ceres::Problem problem(ProblemOptions());
    ProblemSink sink(&problem);
    std::set<int> knots;
    for (const auto& kf : window_) {
      for (const PointAssociation& a : kf->assoc) {
        knots.insert(a.segment);
        knots.insert(a.segment + 1);
      }
    }
    for (int id : PriorKnotIds()) knots.insert(id);
    for (int id : knots) {
      if (frozen_.count(id)) Reactivate(id);
    }
    std::set<int> tags = PriorTagIds();
    for (const auto& kf : window_) {
      for (const TagObservation& o : kf->tags) tags.insert(o.tag);
    }
    std::set<int> walls = PriorWallIds();
    for (const auto& kf : window_) {
      for (const auto& o : kf->walls) walls.insert(o.wall);
    }
    for (const auto& kf : window_) builder_->AddKeyframeBlocks(&problem, &kf->state);
    for (int id : knots) builder_->AddKnotBlock(&problem, store_.knot(id));
    if (config_.factors.wall.enabled) {
      // A wall marginalised out of the prior and seen again is a fresh variable from its last
      // value, without its old information (like a revisited knot).
      for (int id : walls) builder_->AddWallBlock(&problem, store_.wall(id));
    }
    if (config_.factors.tags.enabled) {
      for (int id : tags) builder_->AddTagBlock(&problem, store_.tag(id), frozen_tags_.count(id));
    }
    for (size_t i = 0; i < window_.size(); ++i) {
      Keyframe& kf = *window_[i];
      if (i > 0 && kf.pim) {
        if (kf.pim->NeedsReintegration(window_[i - 1]->state.Bias())) {
          kf.pim->Reintegrate(window_[i - 1]->state.Bias());
        }
        builder_->AddImu(&sink, &window_[i - 1]->state, &kf.state, *kf.pim);
      } else if (i > 0) {
        builder_->AddBiasWalk(&sink, &window_[i - 1]->state, &kf.state, kf.gap_dt);
      }
      if (kf.first) {
        AddInitialPriors(&sink, &kf.state);
      }
      AddRestartPriors(&sink, &kf);
      if (kf.still) builder_->AddZeroVelocity(&sink, &kf.state, config_.window.zupt_sigma);
      builder_->AddCylinder(&sink, &kf.state, kf.points, kf.assoc, &store_);
      AddWallFactors(&sink, &kf);
      if (i == 0) rep->tags_gated = 0;
      const int added = AddTagFactors(&sink, &kf);
      if (config_.factors.tags.enabled) rep->tags_gated += static_cast<int>(kf.tags.size()) - added;
    }

    for (int id : knots) {
      if (knots.count(id + 1) && !absorbed_pairs_.count(id)) {
        builder_->AddKnotPair(&sink, store_.knot(id), store_.knot(id + 1), config_.chain);
      }
      if (knots.count(id + 1) && knots.count(id + 2) && !absorbed_triples_.count(id)) {
        builder_->AddKnotTriple(&sink, store_.knot(id), store_.knot(id + 1), store_.knot(id + 2),
                                config_.chain);
      }
      auto kp = knot_priors_.find(id);
      if (kp != knot_priors_.end() && config_.factors.prior.enabled) {
        sink.Add(KnotPrior(kp->second, config_.window.knot_prior_sigma), nullptr,
                 {store_.knot(id)->block});
      }
    }
    if (prior_) problem.AddResidualBlock(prior_->Clone(), nullptr, prior_blocks_);
    // Tags whose every detection was gated out (and that the prior does not hold) carry
    // nothing in this solve.
    for (int id : tags) {
      double* b = store_.tag(id)->pose;
      std::vector<ceres::ResidualBlockId> rb;
      if (problem.HasParameterBlock(b)) {
        problem.GetResidualBlocksForParameterBlock(b, &rb);
        if (rb.empty()) problem.RemoveParameterBlock(b);
      }
    }
    ceres::Solver::Options so;
    // Sparse: a cylinder row touches 18 of ~300 columns; the dense normal equations
    // cost 10x more at this size.
    so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
    so.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
    so.max_num_iterations = config_.window.max_iterations;
    if (config_.window.trust_region_strategy == "dogleg") {
      so.trust_region_strategy_type = ceres::DOGLEG;
    }
    if (config_.window.carry_trust_region && trust_region_ > 0) {
      // Ceres restarts every Solve at a radius of 1e4, i.e. a damping of 1e-4 x diag(J^T J):
      // directions the data determine weakly (the knots' tangent zig-zag, the map's tilt) then
      // move by a fraction of their Gauss-Newton step per iteration and never converge in 4;
      // the warm-started window continues one optimisation from scan to scan, so its trust
      // region continues too (a persistent Levenberg-Marquardt).
      // Never below Ceres' default start (a solve that ended on rejected steps must not leave
      // the next one crawling), never above the cap (1e12 let single steps overshoot: seeds
      // 1 and 5 of the 60 s flight got worse).
      const double lo = so.initial_trust_region_radius;
      so.initial_trust_region_radius =
          std::clamp(trust_region_, lo, std::max(lo, config_.window.max_initial_trust_region));
    }
    if (config_.window.max_trust_region > 0) {
      so.max_trust_region_radius = config_.window.max_trust_region;
      so.initial_trust_region_radius =
          std::min(so.initial_trust_region_radius, so.max_trust_region_radius);
    }
    so.max_solver_time_in_seconds = config_.window.max_solve_time;
    so.num_threads = 1;
    so.logging_type = ceres::SILENT;
    ceres::Solver::Summary sum;
    const auto tc = Clock::now();
    ceres::Solve(so, &problem, &sum);
    rep->ceres_ms += Ms(tc, Clock::now());
    if (!sum.iterations.empty()) trust_region_ = sum.iterations.back().trust_region_radius;
    rep->iterations += static_cast<int>(sum.iterations.size()) - 1;
    const int every = config_.window.observability_every;
    if (round + 1 == config_.window.rounds && every > 0 && ++solves_ % every == 0) {
      const auto to = Clock::now();
      ComputeObservability(&problem, rep);
      rep->observability_ms += Ms(to, Clock::now());
    }
  }
  std::string why;
  if (const int kept = SyncMapFromStore(&why)) {
    spdlog::debug("window: {} knot moves kept back ({})", kept, why);
  }
  MaybeRegisterTagMap();
}

void Estimator::ComputeObservability(ceres::Problem* problem, ScanReport* rep) {
  Keyframe& kf = *window_.back();
  Eigen::MatrixXd S;
  if (!MarginalCovariance(problem, kf.state.pose, &S).ok()) return;
  const Eigen::Matrix3d R = kf.state.T_W_B().q.toRotationMatrix();
  const Eigen::Matrix3d S_rot = R * S.topLeftCorner<3, 3>() * R.transpose();
  const Eigen::Matrix3d S_pos = R * S.bottomRightCorner<3, 3>() * R.transpose();
  const SpinePoint sp = map_.ClosestPoint(kf.state.T_W_B().p);
  const Eigen::Matrix3d A = map_.FrameA(sp.u);
  Observability o;
  o.t_ns = kf.state.t_ns;
  o.s = sp.s;
  o.sigma_axial = std::sqrt(std::max(0.0, A.col(0).dot(S_pos * A.col(0))));
  o.sigma_lateral = std::sqrt(std::max(0.0, A.col(1).dot(S_pos * A.col(1))));
  o.sigma_vertical = std::sqrt(std::max(0.0, A.col(2).dot(S_pos * A.col(2))));
  o.sigma_roll = std::sqrt(std::max(0.0, A.col(0).dot(S_rot * A.col(0))));
  auto info = [](double s) { return s > 0 ? 1 / (s * s) : 0.0; };
  o.info_axial = info(o.sigma_axial);
  o.info_lateral = info(o.sigma_lateral);
  o.info_vertical = info(o.sigma_vertical);
  o.info_roll = info(o.sigma_roll);
  rep->observability = o;
  observability_.push_back(o);
}

void Estimator::Marginalise() {
  auto too_long = [&] {
    if (window_.size() < 2) return false;
    if (static_cast<int>(window_.size()) > config_.window.keyframes) return true;
    return config_.window.max_span > 0 &&
           (window_.back()->state.t_ns - window_.front()->state.t_ns) * 1e-9 >
               config_.window.max_span;
  };
  while (too_long()) {
    Keyframe& old = *window_.front();
    std::set<int> seen_later, variable;
    for (size_t i = 1; i < window_.size(); ++i) {
      for (const PointAssociation& a : window_[i]->assoc) {
        seen_later.insert(a.segment);
        seen_later.insert(a.segment + 1);
      }
    }
    for (const PointAssociation& a : old.assoc) {
      variable.insert(a.segment);
      variable.insert(a.segment + 1);
    }
    for (int id : PriorKnotIds()) variable.insert(id);
    variable.insert(seen_later.begin(), seen_later.end());
    std::set<int> drop;
    for (int id : variable) {
      if (!frozen_.count(id) && !seen_later.count(id)) drop.insert(id);
    }
    Marginalizer m;
    for (size_t i = 0; i < window_.size(); ++i) {
      KeyframeState* s = &window_[i]->state;
      m.AddBlock(s->pose, 7, builder_->pose_manifold(), i == 0);
      m.AddBlock(s->velocity, 3, nullptr, i == 0);
      m.AddBlock(s->bias, 6, nullptr, i == 0);
    }
    for (int id : variable) {
      if (!frozen_.count(id)) {
        m.AddBlock(store_.knot(id)->block, 7, builder_->knot_manifold(), drop.count(id) > 0);
      }
    }
    // Tags like knots: variable if the old keyframe or the prior holds them (and they are not
    // frozen constants); dropped (then frozen) when no later window keyframe sees them.
    std::set<int> tag_later, tag_variable = PriorTagIds(), tag_drop;
    const int min_kf = config_.tags.marginalise_min_keyframes;
    auto marg_tag = [&](int id) {
      if (!config_.factors.tags.enabled || min_kf < 0) return false;
      auto it = tag_keyframes_.find(id);
      return it != tag_keyframes_.end() && it->second >= min_kf;
    };
    std::set<int> from_prior;
    from_prior.swap(tag_variable);
    if (config_.factors.tags.enabled) tag_variable = from_prior;
    for (size_t i = 1; i < window_.size(); ++i) {
      for (const TagObservation& o : window_[i]->tags) tag_later.insert(o.tag);
    }
    for (const TagObservation& o : old.tags) {
      if (marg_tag(o.tag) && o.area >= config_.tags.marginalise_min_area_px) {
        tag_variable.insert(o.tag);
      }
    }
    for (int id : tag_variable) {
      if (frozen_tags_.count(id) || !store_.tag(id)) continue;
      const bool dropped = !tag_later.count(id);
      if (dropped) tag_drop.insert(id);
      m.AddBlock(store_.tag(id)->pose, 7, builder_->pose_manifold(), dropped);
    }
    // Walls like knots: variable if the old keyframe or the prior holds them; dropped (out of
    // the prior, their values kept) when no later window keyframe sees them.
    if (config_.factors.wall.enabled) {
      std::set<int> wall_later;
      std::set<int> wall_variable = PriorWallIds();
      for (size_t i = 1; i < window_.size(); ++i) {
        for (const auto& o : window_[i]->walls) wall_later.insert(o.wall);
      }
      for (const auto& o : old.walls) wall_variable.insert(o.wall);
      for (int id : wall_variable) {
        m.AddBlock(store_.wall(id)->block, 4, builder_->wall_manifold(), !wall_later.count(id));
      }
      AddWallFactors(&m, &old);
    }
    {
      // Marginalised: detections (>= marginalise_min_area_px) of tags seen by
      // marginalise_min_keyframes keyframes or held by the prior already; the others leave
      // with the keyframe. All detections marginalised made the 60 s flight diverge
      // (bench/tunnel_tags_bench.sh: axial RMS 1.7 m, 0.62 m without tags), only close ones
      // did not (0.38 m): distant views determine a tag poorly, and their linearisation
      // frozen into a prior that is already over-confident axially (issue 6's NEES) pulls
      // the velocity off on the return leg.
      // Registered map tags are fixed: their detections are marginalised (map_marginalise).
      auto use = [&](const TagObservation& o) {
        if (config_.factors.tags.enabled && config_.tags.map_marginalise && MapTag(o.tag)) {
          return true;
        }
        return (marg_tag(o.tag) || from_prior.count(o.tag) > 0) &&
               o.area >= config_.tags.marginalise_min_area_px;
      };
      for (const TagObservation& o : old.tags) {
        if (!use(o) && !tag_later.count(o.tag)) tag_drop.insert(o.tag);
      }
      AddTagFactors(&m, &old, use);
    }
    if (window_.size() > 1 && window_[1]->pim) {
      builder_->AddImu(&m, &old.state, &window_[1]->state, *window_[1]->pim);
    } else if (window_.size() > 1) {
      builder_->AddBiasWalk(&m, &old.state, &window_[1]->state, window_[1]->gap_dt);
    }
    if (old.first) {
      AddInitialPriors(&m, &old.state);
    }
    AddRestartPriors(&m, &old);
    if (old.still) builder_->AddZeroVelocity(&m, &old.state, config_.window.zupt_sigma);
    builder_->AddCylinder(&m, &old.state, old.points, old.assoc, &store_);
    if (prior_) m.Add(prior_->Clone(), nullptr, prior_blocks_);
    // Chain factors (pairs a, a + 1 and bend-change triples a .. a + 2) on a dropped knot go
    // into the prior. One with a frozen knot is dropped, not absorbed: absorbing it would tie
    // the prior to a constant (the map behind), i.e. claim an absolute axial position.
    auto absorb = [&](int id, int span, std::set<int>* absorbed) {
      for (int a = id - span + 1; a <= id; ++a) {
        if (absorbed->count(a)) continue;
        std::vector<KnotState*> ks;
        bool usable = true;
        for (int k = a; k < a + span && usable; ++k) {
          ks.push_back(store_.knot(k));
          usable = ks.back() && (k == id || !frozen_.count(k));
        }
        if (!usable) continue;
        for (int k = a; k < a + span; ++k) {
          if (!variable.count(k)) {
            m.AddBlock(store_.knot(k)->block, 7, builder_->knot_manifold(), false);
          }
        }
        if (span == 2) {
          builder_->AddKnotPair(&m, ks[0], ks[1], config_.chain);
        } else {
          builder_->AddKnotTriple(&m, ks[0], ks[1], ks[2], config_.chain);
        }
        absorbed->insert(a);
      }
    };
    for (int id : drop) {
      absorb(id, 2, &absorbed_pairs_);
      absorb(id, 3, &absorbed_triples_);
    }
    // Slide priors leave with their knot (dropped knots are variable and not frozen).
    for (int id : drop) {
      auto it = knot_priors_.find(id);
      if (it == knot_priors_.end()) continue;
      if (config_.factors.prior.enabled) {
        m.Add(KnotPrior(it->second, config_.window.knot_prior_sigma), nullptr,
              {store_.knot(id)->block});
      }
      knot_priors_.erase(it);
    }
    MarginalizationReport mr;
    std::unique_ptr<MarginalizationPriorFactor> prior;
    std::vector<double*> blocks;
    if (Status st = m.Compute(&prior, &blocks, &mr); !st.ok()) {
      spdlog::warn(
          "marginalisation failed ({}); the window drops its oldest keyframe without a "
          "prior",
          st.message());
      prior.reset();
      blocks.clear();
    }
    prior_ = std::move(prior);
    prior_blocks_ = blocks;
    frozen_.insert(drop.begin(), drop.end());
    frozen_tags_.insert(tag_drop.begin(), tag_drop.end());
    if (map_.size() >= 2) {
      const Pose T = old.state.T_W_B();
      const LocalPosition lp = map_.ToLocal(T.p);
      Eigen::Matrix<double, 6, 1> l;
      l << lp.s, lp.y, lp.z, map_.LocalAttitude(lp.s, T.q.toRotationMatrix());
      old.local = l;
    }
    history_.push_back(std::move(window_.front()));
    window_.pop_front();
    window_.front()->first = false;
  }
}

KeyframeEstimate Estimator::EstimateOf(const Keyframe& kf) {
  KeyframeEstimate e;
  e.t_ns = kf.state.t_ns;
  e.T_W_B = kf.state.T_W_B();
  e.v_W = kf.state.v_W();
  e.bias = kf.state.Bias();
  e.T_W_B_realtime = kf.T_realtime;
  e.covariance = kf.covariance;
  e.local = kf.local;
  e.tag_observations = static_cast<int>(kf.tags.size());
  return e;
}

std::optional<KeyframeEstimate> Estimator::LatestState() const {
  if (window_.empty()) return std::nullopt;
  return EstimateOf(*window_.back());
}

std::vector<KeyframeEstimate> Estimator::Keyframes() const {
  std::vector<KeyframeEstimate> out;
  for (const auto& kf : history_) out.push_back(EstimateOf(*kf));
  for (const auto& kf : window_) out.push_back(EstimateOf(*kf));
  return out;
}

Status Estimator::SolveBatch(BatchReport* report) {
  const auto t0 = Clock::now();
  BatchReport rep;
  std::vector<Keyframe*> kfs;
  for (auto& kf : history_) kfs.push_back(kf.get());
  for (auto& kf : window_) kfs.push_back(kf.get());
  if (kfs.size() < 2) return Status::Error("batch: fewer than two keyframes");
  std::vector<KnotState*> knots;
  for (const auto& [id, ks] : store_.knots()) knots.push_back(ks.get());
  ceres::Solver::Summary sum;
  std::vector<std::vector<PointAssociation>> assoc(kfs.size());
  // The first round with a wide robust loss on the cylinder residuals: where passes over the
  // same stretch drifted apart (the window does not close loops), the tight loss would
  // reject the points of one pass as outliers instead of pulling the passes together.
  FactorsConfig wide = config_.factors;
  wide.cylinder.loss_scale = std::max(wide.cylinder.loss_scale, config_.batch.first_loss_scale);
  const FactorBuilder wide_builder(wide, noise_, T_B_L_, config_.map);
  const FactorBuilder* first_round = config_.batch.rounds > 1 ? &wide_builder : builder_.get();
  for (int round = 0; round < config_.batch.rounds; ++round) {
    KnotChain chain(config_.map);
    int offset = 0;
    bool reassociate = true;
    if (Status st = ChainFromStore(store_, config_.map, &chain, &offset); !st.ok()) {
      if (round == 0) {
        return Status::Error("batch: the map's knots are not a consistent chain (" + st.message() +
                             ")");
      }
      // A round moved knots into an inconsistent chain (chord or tangent limits): solve on
      // with the previous round's associations rather than lose the work.
      spdlog::warn("batch round {}: {}; keeping the previous associations", round + 1,
                   st.message());
      reassociate = false;
    }
    ceres::Problem problem(ProblemOptions());
    ProblemSink sink(&problem);
    for (Keyframe* kf : kfs) builder_->AddKeyframeBlocks(&problem, &kf->state);
    for (KnotState* k : knots) builder_->AddKnotBlock(&problem, k);
    if (config_.factors.wall.enabled) {
      for (const auto& [id, ws] : store_.walls()) builder_->AddWallBlock(&problem, ws.get());
    }
    if (config_.factors.tags.enabled) {
      for (const auto& [id, ts] : store_.tags()) {
        builder_->AddTagBlock(&problem, ts.get(), MapTag(id));  // a registered map: fixed
      }
    }
    rep.residuals = 0;
    for (size_t i = 0; i < kfs.size(); ++i) {
      Keyframe& kf = *kfs[i];
      if (i > 0 && kf.pim) {
        if (kf.pim->NeedsReintegration(kfs[i - 1]->state.Bias())) {
          kf.pim->Reintegrate(kfs[i - 1]->state.Bias());
        }
        rep.residuals += builder_->AddImu(&sink, &kfs[i - 1]->state, &kf.state, *kf.pim);
      } else if (i > 0) {
        rep.residuals += builder_->AddBiasWalk(&sink, &kfs[i - 1]->state, &kf.state, kf.gap_dt);
      }
      if (i == 0) {
        rep.residuals += AddInitialPriors(&sink, &kf.state);
      }
      rep.residuals += AddRestartPriors(&sink, &kf);
      if (kf.still) {
        rep.residuals += builder_->AddZeroVelocity(&sink, &kf.state, config_.window.zupt_sigma);
      }
      if (reassociate) {
        ScanAssociationStats st;
        assoc[i] = builder_->Associate(kf.state, kf.points, chain, &st);
        for (PointAssociation& a : assoc[i]) a.segment += offset;
      }
      rep.residuals += (round == 0 ? *first_round : *builder_)
                           .AddCylinder(&sink, &kf.state, kf.points, assoc[i], &store_);
      rep.residuals += AddTagFactors(&sink, &kf);
      rep.residuals += AddWallFactors(&sink, &kf);
    }
    rep.residuals += builder_->AddKnotChain(&sink, &store_, config_.chain);
    if (config_.factors.prior.enabled) {
      for (const auto& [id, k] : knot_initial_) {
        if (KnotState* ks = store_.knot(id)) {
          sink.Add(KnotPrior(k, config_.batch.knot_prior_sigma), nullptr, {ks->block});
          ++rep.residuals;
        }
      }
    }
    ceres::Solver::Options so;
    so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;  // SuiteSparse CHOLMOD
    so.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
    so.max_num_iterations = config_.batch.max_iterations;
    so.num_threads = 1;
    so.logging_type = ceres::SILENT;
    ceres::Solve(so, &problem, &sum);
    if (round == 0) rep.cost_initial = sum.initial_cost;
    rep.cost_final = sum.final_cost;
    rep.iterations += static_cast<int>(sum.iterations.size()) - 1;
    rep.termination = sum.message;
    spdlog::info("batch round {}/{}: {}", round + 1, config_.batch.rounds, sum.BriefReport());
    if (!sum.IsSolutionUsable()) return Status::Error("batch: " + sum.message);
    if (round + 1 == config_.batch.rounds && config_.batch.covariance_every > 0) {
      const auto tc = Clock::now();
      // ComputeMarginalCovariances (CHOLMOD, the wanted poses ordered last) rather than
      // ceres::Covariance's SuiteSparse QR: on bench/estimator_bench.sh's 60 s flight 0.3 s
      // against 2.5 s; both give the tangent-space marginals with the robust losses applied
      // (tests/solvers/marginal_covariance_test.cc compares them; here the sigmas within
      // 0.56 %, the regulariser's share).
      std::vector<double*> wanted;
      for (size_t i = 0; i < kfs.size(); i += config_.batch.covariance_every) {
        wanted.push_back(kfs[i]->state.pose);
      }
      // ... and every variable tag's (not a registered map's fixed ones).
      std::vector<int> tag_ids;
      for (const auto& [id, ts] : store_.tags()) {
        if (problem.HasParameterBlock(ts->pose) && !problem.IsParameterBlockConstant(ts->pose)) {
          tag_ids.push_back(id);
          wanted.push_back(ts->pose);
        }
      }
      MarginalCovariances mc;
      const Status cs = ComputeMarginalCovariances(&problem, wanted, &mc);
      tag_covariance_.clear();
      if (cs.ok()) {
        size_t k = 0;
        for (size_t i = 0; i < kfs.size(); i += config_.batch.covariance_every, ++k) {
          kfs[i]->covariance = Eigen::Matrix<double, 6, 6>(mc.covariance[k]);
        }
        for (int id : tag_ids) tag_covariance_[id] = mc.covariance[k++];
        if (mc.weak_directions > 0) {
          spdlog::warn(
              "batch: {} directions nothing determines (weakest pivot {:.3g}); their "
              "poses' covariances are huge",
              mc.weak_directions, mc.weakest_pivot);
        }
      } else {
        spdlog::warn("batch: covariance computation failed: {}", cs.message());
      }
      rep.covariance_s = std::chrono::duration<double>(Clock::now() - tc).count();
    }
  }
  frozen_.clear();
  frozen_tags_.clear();
  for (const auto& [id, T] : tag_map_) {
    if (MapTag(id)) frozen_tags_.insert(id);
  }
  std::string why;
  if (const int kept = SyncMapFromStore(&why)) {
    spdlog::warn(
        "batch: {} knots kept at their window values, their moves do not make a chain "
        "({})",
        kept, why);
  }
  for (Keyframe* kf : kfs) kf->local.reset();  // one joint solution: the final map holds
  rep.keyframes = static_cast<int>(kfs.size());
  rep.knots = static_cast<int>(knots.size());
  rep.wall_s = std::chrono::duration<double>(Clock::now() - t0).count();
  if (report) *report = rep;
  return Status::Ok();
}

}  // namespace tunnelsam

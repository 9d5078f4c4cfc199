#include "solvers/tag_slam.h"

#include <ceres/ceres.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <functional>
#include <optional>
#include <set>
#include <unordered_map>
#include <utility>

#include "core/common/progress.h"
#include "core/geometry/manifolds.h"
#include "core/geometry/so3.h"
#include "core/io/approximate_sync.h"
#include "factors/pose_prior_factor.h"
#include "factors/relative_pose_factor.h"
#include "factors/tag_coordinate_factor.h"
#include "factors/tag_corner_factor.h"
#include "factors/tag_distance_factor.h"
#include "frontends/tags/tag_view_pose.h"
#include "solvers/marginal_covariance.h"

namespace tunnelsam {

bool TagSlamConfig::IsValid(std::string* why) const {
  auto fail = [why](const std::string& m) {
    if (why) *why = "tagslam." + m;
    return false;
  };
  if (corner_loss != "none" && corner_loss != "huber" && corner_loss != "cauchy") {
    return fail("corner_loss must be none, huber or cauchy (got " + corner_loss + ")");
  }
  if (!(corner_loss_scale > 0)) return fail("corner_loss_scale must be > 0");
  if (max_iterations < 1) return fail("max_iterations must be >= 1");
  if (subgraph_max_iterations < 1) return fail("subgraph_max_iterations must be >= 1");
  if (!(subgraph_function_tolerance > 0)) return fail("subgraph_function_tolerance must be > 0");
  if (!(subgraph_initial_trust_region > 0)) {
    return fail("subgraph_initial_trust_region must be > 0");
  }
  if (!(function_tolerance > 0)) return fail("function_tolerance must be > 0");
  if (!(initial_trust_region > 0)) return fail("initial_trust_region must be > 0");
  if (!(refine_until >= 0 && refine_until <= 1)) return fail("refine_until must be in [0, 1]");
  if (!(refine_growth > 1 && refine_growth < 1e6)) return fail("refine_growth must be > 1");
  if (trust_region != "levenberg_marquardt" && trust_region != "dogleg") {
    return fail("trust_region must be levenberg_marquardt or dogleg (got " + trust_region + ")");
  }
  if (threads < 1) return fail("threads must be >= 1");
  if (!(max_ambiguity_ratio > 0)) return fail("max_ambiguity_ratio must be > 0");
  return true;
}

namespace {

// Ends a solve at the first iterate whose largest factor error is within the gate.
class StopAtGate final : public ceres::IterationCallback {
 public:
  StopAtGate(std::function<double()> max_error, double limit)
      : max_error_(std::move(max_error)), limit_(limit) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary&) override {
    return max_error_() <= limit_ ? ceres::SOLVER_TERMINATE_SUCCESSFULLY : ceres::SOLVER_CONTINUE;
  }

 private:
  std::function<double()> max_error_;
  double limit_;
};

Matrix6d DiagSqrtInfo(double rot_sigma, double pos_sigma) {
  return PosePriorFactor::SqrtInformation(Eigen::Vector3d::Constant(rot_sigma),
                                          Eigen::Vector3d::Constant(pos_sigma));
}

// The final batch's Schur solver. Ceres eliminates an independent set of the variable
// blocks (mostly the per-frame poses) and factorises the reduced system over the rest. Where
// that is small and dense, a dense Cholesky of it beats the sparse one (test_13: 113 tags,
// boards and extrinsics, 678 columns: linear solver 0.30 -> 0.26 s of the final batch); where
// it is not, dense Schur is ruinous (test_2, ~3000 columns: 2.2 s against 0.13; test_11 264 s
// against 0.20). The set is estimated as Ceres finds it (greedy, lowest degree first; Ceres
// does not expose its own).
constexpr int kMaxDenseSchurDim = 1000;

void ChooseSchurSolver(ceres::Problem* p, ceres::Solver::Options* so) {
  so->linear_solver_type = ceres::SPARSE_SCHUR;
  std::vector<double*> all, blocks;
  p->GetParameterBlocks(&all);
  std::unordered_map<const double*, int> index;
  for (double* b : all) {
    if (p->IsParameterBlockConstant(b)) continue;
    index[b] = static_cast<int>(blocks.size());
    blocks.push_back(b);
  }
  std::vector<std::vector<int>> nbr(blocks.size());
  std::vector<ceres::ResidualBlockId> ids;
  p->GetResidualBlocks(&ids);
  std::vector<double*> pbs;
  std::vector<int> vars;
  for (ceres::ResidualBlockId id : ids) {
    p->GetParameterBlocksForResidualBlock(id, &pbs);
    vars.clear();
    for (double* b : pbs) {
      const auto it = index.find(b);
      if (it != index.end()) vars.push_back(it->second);
    }
    for (int a : vars) {
      for (int b : vars) {
        if (a != b) nbr[a].push_back(b);
      }
    }
  }
  for (auto& n : nbr) {
    std::sort(n.begin(), n.end());
    n.erase(std::unique(n.begin(), n.end()), n.end());
  }
  std::vector<int> order(blocks.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = static_cast<int>(i);
  std::stable_sort(order.begin(), order.end(),
                   [&](int a, int b) { return nbr[a].size() < nbr[b].size(); });
  std::vector<char> state(blocks.size(), 0);  // 0 free, 1 eliminated, 2 next to one
  int reduced = 0;
  for (int v : order) {
    if (state[v] != 0) continue;
    state[v] = 1;
    for (int w : nbr[v]) state[w] = 2;
  }
  for (size_t i = 0; i < blocks.size(); ++i) {
    if (state[i] != 1) reduced += p->ParameterBlockTangentSize(blocks[i]);
  }
  if (reduced > kMaxDenseSchurDim) return;
  // ... and dense: at least half its block pairs filled (test_13's tags are all seen together;
  // test_22's 62 remaining blocks, a chain of frames, fill a fraction and took 8.1 -> 11.8 ms
  // with dense Schur).
  std::vector<int> f_of(blocks.size(), -1);
  int nf = 0;
  for (size_t i = 0; i < blocks.size(); ++i) {
    if (state[i] != 1) f_of[i] = nf++;
  }
  std::vector<char> filled(static_cast<size_t>(nf) * nf, 0);
  auto fill = [&](int a, int b) { filled[static_cast<size_t>(f_of[a]) * nf + f_of[b]] = 1; };
  for (size_t i = 0; i < blocks.size(); ++i) {
    if (state[i] == 1) {
      for (int a : nbr[i]) {
        for (int b : nbr[i]) fill(a, b);
      }
    } else {
      fill(static_cast<int>(i), static_cast<int>(i));
      for (int w : nbr[i]) {
        if (state[w] != 1) fill(static_cast<int>(i), w);
      }
    }
  }
  const size_t n_filled = std::count(filled.begin(), filled.end(), 1);
  spdlog::debug(
      "tags: Schur: {} of {} blocks eliminated, reduced system {} columns, {:.0f} % filled",
      blocks.size() - nf, blocks.size(), reduced, 100.0 * n_filled / filled.size());
  if (2 * n_filled < filled.size()) return;
  // Ceres computes its own set again (not passed: a ParameterBlockOrdering orders a group's
  // blocks by address, so the elimination order — and the rounding — would change with the
  // heap layout, run to run).
  so->linear_solver_type = ceres::DENSE_SCHUR;
}

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(q * (v.size() - 1) + 0.5));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}

}  // namespace

struct TagSlam::Impl {
  struct Var {
    std::array<double, 7> x{0, 0, 0, 0, 0, 0, 1};
    bool known = false;
    std::string name;
  };
  struct Camera {
    std::string name;
    CameraModel model;
    int rig = -1;
    bool wiggle = false;
    double wiggle_rot = 0, wiggle_trans = 0;
  };
  struct Body {
    const TagslamBody* cfg = nullptr;
    bool fake_odom = false;
    Matrix6d fake_odom_S = Matrix6d::Zero();
    // Odometry (TagSLAM's odometry_processor): the body's odometry pose per frame, and the
    // delta and square-root information from frame f-1 to f (index f; f = 0 unused).
    std::vector<std::optional<Pose>> odom;
    std::vector<Pose> odom_D;
    std::vector<Matrix6d> odom_S;
    bool has_odom() const { return !odom.empty(); }
  };
  struct Tag {
    int id = -1, body = -1;
    double size = 0;
  };
  struct Obs {  // one detection
    int cam = -1, tag = -1;
    int hamming = 0;
    std::array<Eigen::Vector2d, 4> uv;
    int state = 0;                    // 0: pending, 1: accepted, 2: gated
    std::optional<TagViewPose> view;  // computed once (frames are revisited)
  };
  struct Frame {
    int64_t t_ns = 0;
    std::vector<Obs> obs;
  };
  struct CornerFac {
    int frame, cam, tag;
    std::array<Eigen::Vector2d, 4> uv;
    Var *rig, *camv, *body, *tagv;
    Obs* obs;
  };
  struct PriorFac {
    Var* v;
    Pose T0;
    Matrix6d S;
  };
  struct RelFac {
    Var *a, *b;
    Pose D;
    Matrix6d S;
  };
  struct CoordFac {
    Var *body, *tag;
    Eigen::Vector3d c, n;
    double length, sigma;
  };
  struct DistFac {
    Var *body1, *tag1, *body2, *tag2;
    Eigen::Vector3d c1, c2;
    double distance, sigma;
  };

  const TagSlamInputs& in;
  TagSlamConfig cfg;
  double pixel_noise = 1;
  std::vector<Camera> cams;
  std::vector<Body> bodies;
  std::map<int, Tag> tags;
  std::vector<Frame> frames;
  int unknown_tag_detections = 0;
  std::map<std::string, int> rejected;
  int detections = 0;

  std::deque<Var> vars;  // stable addresses
  std::vector<Var*> static_body_var;
  std::vector<std::map<int, Var*>> dyn_var;  // per body: frame -> var
  std::map<int, Var*> tag_var;
  std::vector<Var*> cam_var;
  std::vector<std::map<int, Var*>> cam_frame_var;
  std::vector<CornerFac> corners;
  std::vector<PriorFac> priors;
  std::vector<RelFac> rels;
  std::vector<CoordFac> coords;
  std::vector<DistFac> dists;

  TagSlamSolution solution;
  TagSlamSigmas sigmas;
  PoseManifold manifold;  // shared, not owned by problems

  explicit Impl(const TagSlamInputs& inputs) : in(inputs) {}

  Var* NewVar(const std::string& name) {
    vars.emplace_back();
    vars.back().name = name;
    return &vars.back();
  }
  static void Set(Var* v, const Pose& T) {
    PoseToBlock(T, v->x.data());
    v->known = true;
  }
  static Pose Get(const Var* v) { return PoseFromBlock(v->x.data()); }

  Status Setup();
  Var* BodyVar(int b, int frame, bool create);
  Var* CamVar(int c, int frame, std::vector<RelFac>* new_rels);
  // Returns the number of detections accepted. A revisit (after later frames established
  // more values, TagSLAM's re-examination of remembered factors) adds no odometry.
  int ProcessFrame(int f, bool revisit);
  Status SetupOdometry();
  // Odometry delta and square-root information from frame fa to fb > fa (composed over the
  // frames between, variances added); false if a frame between has no odometry.
  bool OdomDelta(int b, int fa, int fb, Pose* D, Matrix6d* S) const;
  // Odometry chains extended backwards from the first established pose and across gaps:
  // the bodies with odometry messages, or (`fake`) those with TagSLAM's fake odometry
  // (identity deltas), whose frames without a usable detection TagSLAM poses too.
  void FillOdometryChains(bool fake);
  ceres::LossFunction* CornerLoss() const;
  bool CornerProjects(const CornerFac& c) const {
    const double* x[4] = {c.rig->x.data(), c.body->x.data(), c.tagv->x.data(), c.camv->x.data()};
    double r[8];
    return TagCornerFactor(&cams[c.cam].model, tags.at(c.tag).size, c.uv, pixel_noise)
        .Evaluate(x, r, nullptr);
  }
  void AddCorner(ceres::Problem* p, const CornerFac& c, std::set<Var*>* used) const;
  Status FinalBatch(TagSlamReport* rep);
  // Adds every factor over the established variables; `drop_unprojectable` first removes
  // detections that do not project at the current values (counted as rejected).
  int BuildProblem(ceres::Problem* p, int* n_prior, int* n_meas, bool drop_unprojectable = true);
  double TotalCost(const TagSlamSolution& s, int* kept);
  // Sets every established variable that `s` has to its value there; counts the others.
  int SetFrom(const TagSlamSolution& s);
  ceres::Solver::Options FinalSolverOptions() const;
  Status SolveFrom(const TagSlamSolution& start, TagSlamSolution* out, double* final_cost,
                   int* iterations);
  // Puts every variable back to its value at construction (TotalCost, SolveFrom).
  struct KeepValues {
    explicit KeepValues(Impl* m) : m(m) {
      for (const Var& v : m->vars) saved.push_back(v.x);
    }
    ~KeepValues() {
      size_t i = 0;
      for (Var& v : m->vars) v.x = saved[i++];
    }
    Impl* m;
    std::vector<std::array<double, 7>> saved;
  };
  void Refine(int iterations);
  void Covariances(ceres::Problem* p, bool want_sigmas, TagSlamReport* rep);
  void FillSolution();
  CornerStats Evaluate(const TagSlamSolution& s, bool complete_wiggle) const;
};

Status TagSlam::Impl::Setup() {
  const TagslamConfig& c = in.config;
  pixel_noise = c.pixel_noise > 0 ? c.pixel_noise : 1.0;
  std::map<std::string, int> body_index;
  for (const TagslamBody& b : c.bodies) {
    Body body;
    body.cfg = &b;
    if (b.fake_odom_translation_noise && b.fake_odom_rotation_noise && cfg.fake_odometry) {
      body.fake_odom = true;
      body.fake_odom_S = DiagSqrtInfo(*b.fake_odom_rotation_noise, *b.fake_odom_translation_noise);
    }
    body_index[b.name] = static_cast<int>(bodies.size());
    bodies.push_back(body);
  }
  static_body_var.assign(bodies.size(), nullptr);
  dyn_var.resize(bodies.size());
  const double def_pos = c.body_default_position_noise > 0 ? c.body_default_position_noise : 0.05;
  const double def_rot = c.body_default_rotation_noise > 0 ? c.body_default_rotation_noise : 0.01;
  auto prior_S = [&](const TagslamPosePrior& p, std::optional<double> over_pos,
                     std::optional<double> over_rot) {
    Eigen::Vector3d sp = p.position_noise, sr = p.rotation_noise;
    for (int i = 0; i < 3; ++i) {
      if (over_pos) sp[i] = *over_pos;
      if (over_rot) sr[i] = *over_rot;
      if (!(sp[i] > 0)) sp[i] = def_pos;
      if (!(sr[i] > 0)) sr[i] = def_rot;
    }
    return PosePriorFactor::SqrtInformation(sr, sp);
  };
  for (size_t b = 0; b < bodies.size(); ++b) {
    const TagslamBody& cb = *bodies[b].cfg;
    if (cb.is_static) {
      static_body_var[b] = NewVar("body " + cb.name);
      if (cb.pose) {
        Set(static_body_var[b], cb.pose->T);
        priors.push_back({static_body_var[b], cb.pose->T, prior_S(*cb.pose, {}, {})});
      }
    }
    // A board (TagSLAM's layout): ids row by row from tag_start_id, centres at
    // (col, row) * size * (1 + spacing), tags parallel to the board, with a prior each.
    std::vector<TagslamTag> board_tags;
    if (cb.board) {
      const TagslamBoard& bd = *cb.board;
      for (int row = 0; row < bd.tag_rows; ++row) {
        for (int col = 0; col < bd.tag_columns; ++col) {
          TagslamTag t;
          t.id = bd.tag_start_id + row * bd.tag_columns + col;
          t.size = bd.tag_size;
          TagslamPosePrior pr;
          pr.T = Pose(Eigen::Quaterniond::Identity(),
                      Eigen::Vector3d(col, row, 0) * bd.tag_size * (1 + bd.tag_spacing));
          pr.position_noise.setConstant(std::max(bd.tag_position_noise, 1e-6));
          pr.rotation_noise.setConstant(std::max(bd.tag_rotation_noise, 1e-6));
          t.pose = pr;
          board_tags.push_back(t);
        }
      }
    }
    std::vector<TagslamTag> all_tags = cb.tags;
    all_tags.insert(all_tags.end(), board_tags.begin(), board_tags.end());
    for (const TagslamTag& t : all_tags) {
      if (tags.count(t.id)) {
        return Status::Error(in.dir + "/tagslam.yaml: tag " + std::to_string(t.id) +
                             " is listed on two bodies");
      }
      Tag tag{t.id, static_cast<int>(b), t.size > 0 ? t.size : cb.default_tag_size};
      if (!(tag.size > 0)) {
        return Status::Error(in.dir + "/tagslam.yaml: tag " + std::to_string(t.id) +
                             " has no size (and body " + cb.name + " no default_tag_size)");
      }
      tags[t.id] = tag;
      Var* v = NewVar("tag " + std::to_string(t.id));
      tag_var[t.id] = v;
      if (t.pose) {
        Set(v, t.pose->T);
        priors.push_back(
            {v, t.pose->T,
             prior_S(*t.pose, cb.override_tag_position_noise, cb.override_tag_rotation_noise)});
      }
    }
  }
  // Cameras.
  std::map<std::string, const TagslamCameraPose*> pose_of;
  for (const TagslamCameraPose& p : in.camera_poses) pose_of[p.camera] = &p;
  std::map<std::string, int> cam_of_topic;
  for (const TagslamCamera& tc : in.cameras) {
    Camera cam;
    cam.name = tc.calibration.name;
    cam.model = tc.calibration.model;
    auto it = body_index.find(tc.rig_body);
    if (it == body_index.end()) {
      return Status::Error(in.dir + "/cameras.yaml: camera " + cam.name + " has rig_body '" +
                           tc.rig_body + "', which tagslam.yaml does not define");
    }
    cam.rig = it->second;
    cam.wiggle = cfg.wiggle && (tc.wiggle_rotation > 1e-5 || tc.wiggle_translation > 1e-5);
    cam.wiggle_rot = std::max(tc.wiggle_rotation, 1e-5);
    cam.wiggle_trans = std::max(tc.wiggle_translation, 1e-5);
    cam_of_topic[tc.tagtopic] = static_cast<int>(cams.size());
    Var* v = NewVar("camera " + cam.name);
    auto p = pose_of.find(cam.name);
    if (p != pose_of.end() && p->second->T_rig_cam) {
      Set(v, p->second->T_rig_cam->T);
      if (!p->second->T_rig_cam->sqrt_information.isZero()) {
        priors.push_back({v, p->second->T_rig_cam->T, p->second->T_rig_cam->sqrt_information});
      }
    }
    cam_var.push_back(v);
    cams.push_back(cam);
  }
  cam_frame_var.resize(cams.size());
  // Default body for tags not listed.
  int default_body = -1;
  if (!c.default_body.empty()) {
    auto it = body_index.find(c.default_body);
    if (it == body_index.end()) {
      return Status::Error(in.dir + "/tagslam.yaml: default_body '" + c.default_body +
                           "' is not a body");
    }
    default_body = it->second;
  }
  // Odometry messages per body with an odom topic (sorted by stamp).
  struct OdomMsg {
    int64_t stamp, sequence;
    Pose pose;
  };
  std::map<int, std::vector<OdomMsg>> odom_msgs;
  for (size_t b = 0; b < bodies.size() && cfg.odometry; ++b) {
    const TagslamBody& cb = *bodies[b].cfg;
    if (cb.is_static || cb.odom_topic.empty()) continue;
    auto& v = odom_msgs[static_cast<int>(b)];
    int unusable = 0;  // non-finite pose or a zero quaternion: its frame goes unsynchronised
    for (const BagOdometry& o : in.bag.odometry) {
      if (o.topic != cb.odom_topic) continue;
      if (!o.pose.p.allFinite() || !o.pose.q.coeffs().allFinite() ||
          std::abs(o.pose.q.norm() - 1) > 1e-6) {
        ++unusable;
        continue;
      }
      v.push_back({o.stamp_ns, o.sequence, o.pose});
    }
    if (unusable > 0) {
      spdlog::warn(
          "{}: {} odometry messages on {} have no usable pose (not finite, or a zero "
          "quaternion); skipped",
          in.dir, unusable, cb.odom_topic);
    }
    std::stable_sort(v.begin(), v.end(),
                     [](const OdomMsg& x, const OdomMsg& y) { return x.stamp < y.stamp; });
    if (v.empty()) {
      spdlog::warn("{}: body {} has odom_topic {}, but the bag has no messages on it; no odometry",
                   in.dir, cb.name, cb.odom_topic);
      odom_msgs.erase(static_cast<int>(b));
    }
  }
  // Frames. Exact sync (TagSLAM's default): a frame is a header stamp at which every camera's
  // detection topic and every odometry topic has a message. With use_approximate_sync the
  // frames are the sets of message_filters' ApproximateTime policy over the same topics, fed
  // in bag order (core/io/approximate_sync.h; TagSLAM's flex_sync is a port of it): one
  // message per topic and set, each message in at most one set; the frame's stamp is the
  // first camera's. (Pairing each message with the nearest stamp instead gave two frames the
  // same odometry message on test_22, whose odometry is stamped up to 0.4 s off its frames:
  // rig 2.9 cm / 0.96 deg from TagSLAM over all frames, 0.15 cm / 0.02 deg with the sets.)
  std::vector<int64_t> array_key(in.bag.tag_arrays.size(), -1);
  std::map<int64_t, std::map<int, Pose>> odom_at_frame;
  if (c.use_approximate_sync && !cams.empty()) {
    struct In {
      int64_t sequence, stamp;
      int topic, id;
    };
    std::vector<In> msgs;
    const int n_cams = static_cast<int>(cams.size());
    for (size_t i = 0; i < in.bag.tag_arrays.size(); ++i) {
      const BagTagArray& a = in.bag.tag_arrays[i];
      auto ci = cam_of_topic.find(a.topic);
      if (ci != cam_of_topic.end()) {
        msgs.push_back({a.sequence, a.stamp_ns, ci->second, static_cast<int>(i)});
      }
    }
    std::vector<int> odom_body;
    for (const auto& [b, v] : odom_msgs) {
      const int topic = n_cams + static_cast<int>(odom_body.size());
      odom_body.push_back(b);
      for (size_t k = 0; k < v.size(); ++k) {
        msgs.push_back({v[k].sequence, v[k].stamp, topic, static_cast<int>(k)});
      }
    }
    std::stable_sort(msgs.begin(), msgs.end(),
                     [](const In& x, const In& y) { return x.sequence < y.sequence; });
    ApproximateSyncOptions so;
    so.queue_size = static_cast<size_t>(c.sync_queue_size);
    ApproximateTimeSync sync(n_cams + static_cast<int>(odom_body.size()), so);
    for (const In& m : msgs) sync.Add(m.topic, m.stamp, m.id);
    for (const std::vector<int>& set : sync.sets()) {
      const int64_t key = in.bag.tag_arrays[set[0]].stamp_ns;
      if (odom_at_frame.count(key)) continue;  // a second set at the same stamp: not a frame
      for (int k = 0; k < n_cams; ++k) array_key[set[k]] = key;
      auto& od = odom_at_frame[key];
      for (size_t j = 0; j < odom_body.size(); ++j) {
        od[odom_body[j]] = odom_msgs[odom_body[j]][set[n_cams + j]].pose;
      }
    }
    if (sync.dropped() > 0) {
      spdlog::warn("{}: the approximate sync dropped {} messages (sync_queue_size {})", in.dir,
                   sync.dropped(), c.sync_queue_size);
    }
  }
  std::map<int64_t, Frame> by_time;
  std::set<std::string> unknown_topics;
  std::set<int> warned;
  std::map<int64_t, std::set<int>> cams_at;
  for (size_t ai = 0; ai < in.bag.tag_arrays.size(); ++ai) {
    const BagTagArray& a = in.bag.tag_arrays[ai];
    auto ci = cam_of_topic.find(a.topic);
    if (ci == cam_of_topic.end()) {
      unknown_topics.insert(a.topic);
      continue;
    }
    const int64_t key = c.use_approximate_sync ? array_key[ai] : a.stamp_ns;
    if (key < 0) {
      rejected["unsynchronised"] += static_cast<int>(a.tags.size());
      continue;
    }
    if (!cams_at[key].insert(ci->second).second) {
      rejected["unsynchronised"] += static_cast<int>(a.tags.size());  // second array per frame
      continue;
    }
    Frame& fr = by_time[key];
    fr.t_ns = key;
    for (const BagTag& bt : a.tags) {
      ++detections;
      int id = bt.id;
      for (const TagslamRemap& r : c.remaps) {
        if (r.id == id && a.stamp_ns >= r.start_ns && a.stamp_ns <= r.end_ns &&
            (r.camera.empty() || r.camera == cams[ci->second].name)) {
          id = r.remap_id;
          break;
        }
      }
      bool squashed = false;
      for (const TagslamSquash& s : c.squash) {
        if (s.t_ns == a.stamp_ns && std::count(s.tags.begin(), s.tags.end(), id)) squashed = true;
      }
      if (squashed) {
        ++rejected["squash"];
        continue;
      }
      auto ti = tags.find(id);
      if (ti == tags.end()) {
        if (default_body < 0) {
          ++rejected["unknown_tag"];
          if (c.warn_unknown_tags && warned.insert(id).second) {
            spdlog::warn(
                "{}: tag {} on {} belongs to no body and there is no default_body; "
                "its detections are skipped",
                in.dir, id, a.topic);
          }
          continue;
        }
        const TagslamBody& db = *bodies[default_body].cfg;
        if (!(db.default_tag_size > 0)) {
          ++rejected["unknown_tag"];
          continue;
        }
        tags[id] = Tag{id, default_body, db.default_tag_size};
        tag_var[id] = NewVar("tag " + std::to_string(id));
        ti = tags.find(id);
      }
      const TagslamBody& tb = *bodies[ti->second.body].cfg;
      if (std::count(tb.ignore_tags.begin(), tb.ignore_tags.end(), id)) {
        ++rejected["ignored"];
        continue;
      }
      if (tb.max_hamming_distance >= 0 && bt.hamming > tb.max_hamming_distance) {
        ++rejected["hamming"];
        continue;
      }
      bool finite = true;
      for (const Eigen::Vector2d& p : bt.corners) finite = finite && p.allFinite();
      if (!finite) {
        ++rejected["non_finite"];
        continue;
      }
      Obs ob;
      ob.cam = ci->second;
      ob.tag = id;
      ob.hamming = bt.hamming;
      ob.uv = bt.corners;
      fr.obs.push_back(ob);
    }
  }
  for (const std::string& t : unknown_topics) {
    spdlog::warn("{}: detections on topic {} belong to no camera in cameras.yaml; skipped", in.dir,
                 t);
  }
  auto odom_exact = [](const std::vector<OdomMsg>& v, int64_t t) -> const Pose* {
    auto it = std::lower_bound(v.begin(), v.end(), t,
                               [](const OdomMsg& x, int64_t y) { return x.stamp < y; });
    return it != v.end() && it->stamp == t ? &it->pose : nullptr;
  };
  for (auto& [t, fr] : by_time) {
    bool synced = cams_at[t].size() >= cams.size();
    std::map<int, Pose> od;
    if (c.use_approximate_sync) {
      auto it = odom_at_frame.find(t);
      synced = synced && it != odom_at_frame.end();
      if (synced) od = it->second;
    } else {
      for (const auto& [b, v] : odom_msgs) {
        const Pose* p = odom_exact(v, t);
        synced = synced && p;
        if (p) od[b] = *p;
      }
    }
    if (!synced) {
      rejected["unsynchronised"] += static_cast<int>(fr.obs.size());
      continue;
    }
    for (const auto& [b, p] : od) bodies[b].odom.push_back(p);
    frames.push_back(std::move(fr));
  }
  SetupOdometry();
  // Measurements between tags on static bodies.
  if (cfg.measurements) {
    auto static_tag = [&](int id, Var** body, Var** tag, const std::string& what) -> bool {
      auto it = tags.find(id);
      if (it == tags.end() || !bodies[it->second.body].cfg->is_static) {
        spdlog::warn(
            "{}: {} refers to tag {}, which is not on a static body (or never detected); "
            "skipped",
            in.dir, what, id);
        return false;
      }
      *body = static_body_var[it->second.body];
      *tag = tag_var[id];
      return true;
    };
    for (const TagslamDistance& d : c.distances) {
      DistFac f;
      if (!static_tag(d.tag1, &f.body1, &f.tag1, "distance " + d.name) ||
          !static_tag(d.tag2, &f.body2, &f.tag2, "distance " + d.name))
        continue;
      f.c1 = TagCornerFactor::Corner(d.corner1, tags[d.tag1].size);
      f.c2 = TagCornerFactor::Corner(d.corner2, tags[d.tag2].size);
      f.distance = d.distance;
      f.sigma = d.noise > 0 ? d.noise : 1e-3;
      dists.push_back(f);
    }
    for (const TagslamCoordinate& m : c.coordinates) {
      CoordFac f;
      if (!static_tag(m.tag, &f.body, &f.tag, "coordinate " + m.name)) continue;
      f.c = TagCornerFactor::Corner(m.corner, tags[m.tag].size);
      f.n = m.direction;
      f.length = m.length;
      f.sigma = m.noise > 0 ? m.noise : 1e-3;
      coords.push_back(f);
    }
    for (const TagslamPlane& pl : c.planes) {  // every plane listed (TagSLAM: only the last)
      for (int id : pl.tags) {
        CoordFac f;
        if (!static_tag(id, &f.body, &f.tag, "plane " + pl.name)) continue;
        f.c = Eigen::Vector3d::Zero();
        f.n = pl.direction;
        f.length = pl.distance;
        f.sigma = pl.noise > 0 ? pl.noise : 1e-3;
        coords.push_back(f);
      }
    }
  }
  return Status::Ok();
}

// TagSLAM's odometry noise: fixed (odom_rotation_noise, odom_translation_noise) when both are
// given, else adaptive: the deviation of the delta from constant velocity, clamped to
// [min, max] * dt^2 (odom_acceleration_noise_min/max and the angular pair).
Status TagSlam::Impl::SetupOdometry() {
  for (Body& body : bodies) {
    if (!body.has_odom()) continue;
    double rot = -1, trans = -1, amin = 5, aamin = 5;
    std::optional<double> amax, aamax;
    for (const auto& [k, v] : body.cfg->odom_parameters) {
      if (k == "odom_rotation_noise") rot = v;
      if (k == "odom_translation_noise") trans = v;
      if (k == "odom_acceleration" || k == "odom_acceleration_noise_min") amin = v;
      if (k == "odom_angular_acceleration" || k == "odom_angular_acceleration_noise_min") aamin = v;
      if (k == "odom_acceleration_noise_max") amax = v;
      if (k == "odom_angular_acceleration_noise_max") aamax = v;
    }
    const double amx = amax.value_or(10 * amin), aamx = aamax.value_or(10 * aamin);
    const Pose Tbo = body.cfg->T_body_odom.value_or(Pose());
    body.odom_D.assign(frames.size(), Pose());
    body.odom_S.assign(frames.size(), Matrix6d::Identity());
    Eigen::Vector3d v_last = Eigen::Vector3d::Zero(), w_last = Eigen::Vector3d::Zero();
    for (size_t f = 1; f < frames.size(); ++f) {
      const Pose D = Tbo * body.odom[f - 1]->Inverse() * *body.odom[f] * Tbo.Inverse();
      body.odom_D[f] = D;
      const double dt = std::max(1e-9 * (frames[f].t_ns - frames[f - 1].t_ns), 1e-3);
      const Eigen::Vector3d da = so3::LogQuat(D.q);
      double sr = rot, st = trans;
      if (!(rot > 0 && trans > 0)) {
        const double dpos = (D.p - v_last * dt).norm(), dang = (da - w_last * dt).norm();
        st = std::clamp(dpos, amin * dt * dt, amx * dt * dt);
        sr = std::clamp(dang, aamin * dt * dt, aamx * dt * dt);
      }
      v_last = D.p / dt;
      w_last = da / dt;
      body.odom_S[f] = DiagSqrtInfo(sr, st);
    }
  }
  return Status::Ok();
}

bool TagSlam::Impl::OdomDelta(int b, int fa, int fb, Pose* D, Matrix6d* S) const {
  const Body& body = bodies[b];
  Pose acc;
  Vector6d var = Vector6d::Zero();
  for (int f = fa + 1; f <= fb; ++f) {
    acc = acc * body.odom_D[f];
    var += body.odom_S[f].diagonal().cwiseInverse().cwiseAbs2();
  }
  *D = acc;
  *S = var.cwiseSqrt().cwiseInverse().asDiagonal();
  return true;
}

void TagSlam::Impl::FillOdometryChains(bool fake) {
  for (size_t b = 0; b < bodies.size(); ++b) {
    const Body& body = bodies[b];
    if ((fake ? !body.fake_odom || body.has_odom() : !body.has_odom()) || dyn_var[b].empty()) {
      continue;
    }
    const int bi = static_cast<int>(b);
    // The delta and square-root information from frame f - 1 to f.
    auto D = [&](int f) { return fake ? Pose() : body.odom_D[f]; };
    auto S = [&](int f) { return fake ? body.fake_odom_S : body.odom_S[f]; };
    // Backwards from the first pose, then every frame missing between known ones.
    for (int f = dyn_var[b].begin()->first - 1; f >= 0; --f) {
      Var* next = dyn_var[b].at(f + 1);
      Var* cur = BodyVar(bi, f, true);
      Set(cur, Get(next) * D(f + 1).Inverse());
      rels.push_back({cur, next, D(f + 1), S(f + 1)});
    }
    // Across each gap between established frames g0 < g1: the link a frame's solve made
    // across it (composed odometry, or one fake-odometry link) is replaced by the chain
    // through the gap's frames, so that the odometry over it counts once.
    std::vector<int> posed;
    for (const auto& [f, v] : dyn_var[b]) posed.push_back(f);
    for (size_t i = 0; i + 1 < posed.size(); ++i) {
      const int g0 = posed[i], g1 = posed[i + 1];
      if (g1 == g0 + 1) continue;
      Var* const first = dyn_var[b].at(g0);
      Var* const last = dyn_var[b].at(g1);
      rels.erase(std::remove_if(rels.begin(), rels.end(),
                                [&](const RelFac& r) { return r.a == first && r.b == last; }),
                 rels.end());
      Var* prev = first;
      for (int f = g0 + 1; f < g1; ++f) {
        Var* cur = BodyVar(bi, f, true);
        Set(cur, Get(prev) * D(f));
        rels.push_back({prev, cur, D(f), S(f)});
        prev = cur;
      }
      rels.push_back({prev, last, D(g1), S(g1)});
    }
    // Forwards after the last established frame.
    for (int f = posed.back() + 1; f < static_cast<int>(frames.size()); ++f) {
      Var* prev = dyn_var[b].at(f - 1);
      Var* cur = BodyVar(bi, f, true);
      Set(cur, Get(prev) * D(f));
      rels.push_back({prev, cur, D(f), S(f)});
    }
  }
}

TagSlam::Impl::Var* TagSlam::Impl::BodyVar(int b, int frame, bool create) {
  if (bodies[b].cfg->is_static) return static_body_var[b];
  auto it = dyn_var[b].find(frame);
  if (it != dyn_var[b].end()) return it->second;
  if (!create) return nullptr;
  Var* v = NewVar("body " + bodies[b].cfg->name + " at " + std::to_string(frames[frame].t_ns));
  dyn_var[b][frame] = v;
  return v;
}

TagSlam::Impl::Var* TagSlam::Impl::CamVar(int c, int frame, std::vector<RelFac>* new_rels) {
  if (!cams[c].wiggle) return cam_var[c];
  auto it = cam_frame_var[c].find(frame);
  if (it != cam_frame_var[c].end()) return it->second;
  Var* v = NewVar("camera " + cams[c].name + " at " + std::to_string(frames[frame].t_ns));
  cam_frame_var[c][frame] = v;
  new_rels->push_back(
      {cam_var[c], v, Pose(), DiagSqrtInfo(cams[c].wiggle_rot, cams[c].wiggle_trans)});
  return v;
}

ceres::LossFunction* TagSlam::Impl::CornerLoss() const {
  if (cfg.corner_loss == "huber") return new ceres::HuberLoss(cfg.corner_loss_scale);
  if (cfg.corner_loss == "cauchy") return new ceres::CauchyLoss(cfg.corner_loss_scale);
  return nullptr;
}

void TagSlam::Impl::AddCorner(ceres::Problem* p, const CornerFac& c, std::set<Var*>* used) const {
  const Tag& t = tags.at(c.tag);
  p->AddResidualBlock(new TagCornerFactor(&cams[c.cam].model, t.size, c.uv, pixel_noise),
                      CornerLoss(), c.rig->x.data(), c.body->x.data(), c.tagv->x.data(),
                      c.camv->x.data());
  for (Var* v : {c.rig, c.body, c.tagv, c.camv}) used->insert(v);
}

int TagSlam::Impl::ProcessFrame(int f, bool revisit) {
  Frame& fr = frames[f];
  const TagslamConfig& c = in.config;
  TagViewGates gates;
  gates.min_viewing_angle_deg = cfg.gate_viewing_angle ? c.minimum_viewing_angle : 0;
  gates.min_area_px = cfg.gate_area ? c.minimum_tag_area : 0;
  gates.ambiguity = cfg.gate_ambiguity;
  gates.ambiguity_angle_deg = cfg.ambiguity_angle_deg;
  gates.max_ambiguity_ratio = cfg.max_ambiguity_ratio;
  struct Cand {
    Obs* o;
    TagViewPose view;
    bool done = false;
  };
  std::vector<Cand> cand;
  for (Obs& o : fr.obs) {
    if (o.state != 0) continue;
    if (!o.view) {
      TagViewPose v;
      if (!EstimateTagViewPose(cams[o.cam].model, tags[o.tag].size, o.uv, &v).ok()) {
        ++rejected["no_pose"];
        o.state = 2;
        continue;
      }
      o.view = v;
    }
    const TagViewPose& view = *o.view;
    const std::string gate = FailedGate(view, gates);
    if (!gate.empty()) {
      ++rejected[gate];
      o.state = 2;
      continue;
    }
    cand.push_back({&o, view});
  }
  // Largest tags first: their single-view poses are the most accurate initial values.
  std::stable_sort(cand.begin(), cand.end(),
                   [](const Cand& a, const Cand& b) { return a.view.area_px > b.view.area_px; });
  std::vector<Var*> created;  // new values of this frame (to undo if the frame is dropped)
  std::vector<RelFac> new_rels;
  std::vector<CornerFac> new_corners;
  std::set<Var*> new_known;
  auto mark = [&](Var* v, const Pose& T) {
    Set(v, T);
    new_known.insert(v);
  };
  // Dynamic bodies with (fake) odometry continue from their last pose.
  struct OdomLink {
    int b;
    Var* prev;
    Pose D;
    Matrix6d S;
  };
  std::vector<OdomLink> odom_prev;
  for (size_t b = 0; b < bodies.size() && !revisit; ++b) {
    const Body& body = bodies[b];
    if (body.cfg->is_static || (!body.fake_odom && !body.has_odom()) || dyn_var[b].empty())
      continue;
    const auto last = dyn_var[b].rbegin();
    if (last->first >= f) continue;
    if (body.has_odom()) {
      Pose D;
      Matrix6d S;
      if (!OdomDelta(static_cast<int>(b), last->first, f, &D, &S)) continue;
      odom_prev.push_back({static_cast<int>(b), last->second, D, S});
    } else {
      odom_prev.push_back({static_cast<int>(b), last->second, Pose(), body.fake_odom_S});
    }
  }
  if (cand.empty() && odom_prev.empty()) return 0;
  auto vars_of = [&](const Obs& o, std::array<Var*, 4>* v) {
    const size_t before = vars.size();
    (*v)[0] = BodyVar(cams[o.cam].rig, f, true);
    (*v)[1] = CamVar(o.cam, f, &new_rels);
    (*v)[2] = BodyVar(tags[o.tag].body, f, true);
    (*v)[3] = tag_var[o.tag];
    for (size_t i = before; i < vars.size(); ++i) created.push_back(&vars[i]);
  };
  bool anchored_any = false;
  for (const Var& v : vars) anchored_any = anchored_any || v.known;
  // TagSLAM's order: relative priors before projections. A dynamic body with (fake)
  // odometry starts from its previous pose moved by the odometry, and the frame's solve
  // pulls it to the detections: a single, possibly ambiguous view then cannot flip it into
  // the other basin (on test_14 that made isolated frames 40-50 cm / 5 deg off TagSLAM's).
  auto odometry_first = [&]() {
    bool progress = false;
    for (const OdomLink& l : odom_prev) {
      Var* cur = BodyVar(l.b, f, true);
      if (std::find(created.begin(), created.end(), cur) == created.end() && !cur->known) {
        created.push_back(cur);
      }
      if (!cur->known) {
        mark(cur, Get(l.prev) * l.D);
        progress = true;
      }
    }
    return progress;
  };
  if (cfg.odometry_first) odometry_first();
  for (int sweep = 0; sweep < 100; ++sweep) {
    bool progress = false;
    // Wiggle priors establish a per-frame camera from its static extrinsic and back.
    for (const RelFac& r : new_rels) {
      if (r.a->known && !r.b->known) {
        mark(r.b, Get(r.a));
        progress = true;
      } else if (!r.a->known && r.b->known) {
        mark(r.a, Get(r.b));
        progress = true;
      }
    }
    for (Cand& cd : cand) {
      if (cd.done) continue;
      std::array<Var*, 4> v;
      vars_of(*cd.o, &v);
      // Wiggle priors created just now may already establish the camera.
      for (const RelFac& r : new_rels) {
        if (r.b == v[1] && r.a->known && !r.b->known) mark(r.b, Get(r.a));
      }
      int unknown = 0, which = -1;
      std::set<Var*> distinct;
      for (int i = 0; i < 4; ++i) {
        if (!v[i]->known && distinct.insert(v[i]).second) {
          ++unknown;
          which = i;
        }
      }
      if (unknown == 1 && std::count(v.begin(), v.end(), v[which]) > 1) continue;
      if (unknown > 1) continue;
      const Pose& Tct = cd.view.T_cam_tag;
      if (unknown == 1) {
        const Pose Tr = Get(v[0]), Tc = Get(v[1]), Tb = Get(v[2]), Tt = Get(v[3]);
        Pose T;
        switch (which) {
          case 0:
            T = Tb * Tt * Tct.Inverse() * Tc.Inverse();
            break;
          case 1:
            T = Tr.Inverse() * Tb * Tt * Tct.Inverse();
            break;
          case 2:
            T = Tr * Tc * Tct * Tt.Inverse();
            break;
          default:
            T = Tb.Inverse() * Tr * Tc * Tct;
            break;
        }
        mark(v[which], T);
      }
      cd.done = true;
      progress = true;
      new_corners.push_back({f, cd.o->cam, cd.o->tag, cd.o->uv, v[0], v[1], v[2], v[3], cd.o});
    }
    if (progress) continue;
    // Odometry fallback for dynamic bodies not established by a detection.
    if (odometry_first()) continue;
    // Nothing anchors the graph yet: TagSLAM's subgraph prior on the first rig pose.
    if (!anchored_any && !cand.empty()) {
      std::array<Var*, 4> v;
      vars_of(*cand.front().o, &v);
      Var* anchor = v[0]->known ? v[2] : v[0];
      if (!anchor->known) {
        mark(anchor, Pose());
        priors.push_back({anchor, Pose(),
                          DiagSqrtInfo(c.subgraph_abs_prior_rotation_noise > 0
                                           ? c.subgraph_abs_prior_rotation_noise
                                           : 0.1,
                                       c.subgraph_abs_prior_position_noise > 0
                                           ? c.subgraph_abs_prior_position_noise
                                           : 0.1)});
        anchored_any = true;
        continue;
      }
    }
    break;
  }
  // Fake-odometry factors to this frame's poses.
  for (const OdomLink& l : odom_prev) {
    Var* cur = BodyVar(l.b, f, false);
    if (cur && cur->known) new_rels.push_back({l.prev, cur, l.D, l.S});
  }
  // Keep only wiggle priors whose per-frame camera is used by an accepted corner.
  std::vector<RelFac> rels_kept;
  for (const RelFac& r : new_rels) {
    bool used = r.a->known && r.b->known;
    if (used && cam_var.end() != std::find(cam_var.begin(), cam_var.end(), r.a)) {
      used = std::any_of(new_corners.begin(), new_corners.end(),
                         [&](const CornerFac& cf) { return cf.camv == r.b; });
    }
    if (used) rels_kept.push_back(r);
  }
  // A detection whose corners do not project at these values (a fisheye view of a tag whose
  // estimate is still far off) cannot enter a solve.
  new_corners.erase(std::remove_if(new_corners.begin(), new_corners.end(),
                                   [&](const CornerFac& cf) {
                                     if (CornerProjects(cf)) return false;
                                     ++rejected["no_projection"];
                                     cf.obs->state = 2;
                                     return true;
                                   }),
                    new_corners.end());
  // Refine this frame's new values, the known ones held by TagSLAM's subgraph priors; the
  // subgraph gate.
  bool solve_failed = false;
  if (!new_corners.empty() || !rels_kept.empty()) {
    ceres::Problem::Options po;
    po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    po.loss_function_ownership = ceres::TAKE_OWNERSHIP;
    ceres::Problem p(po);
    std::set<Var*> used;
    for (const CornerFac& cf : new_corners) AddCorner(&p, cf, &used);
    for (const RelFac& r : rels_kept) {
      p.AddResidualBlock(RelativePoseFactor::Create(r.D, r.S), nullptr, r.a->x.data(),
                         r.b->x.data());
      used.insert(r.a);
      used.insert(r.b);
    }
    // TagSLAM's gate: the largest single-factor error (0.5 r^2) after the subgraph solve.
    const double limit = c.max_subgraph_error > 0 ? c.max_subgraph_error : 1e300;
    auto max_factor_error = [&p]() {
      std::vector<ceres::ResidualBlockId> ids;
      p.GetResidualBlocks(&ids);
      double worst = 0;
      for (ceres::ResidualBlockId id : ids) {
        double e = 0;
        if (!p.EvaluateResidualBlock(id, true, &e, nullptr, nullptr)) return 1e300;
        worst = std::max(worst, e);
      }
      return worst;
    };
    ceres::Solver::Options so;
    so.max_num_iterations = cfg.subgraph_max_iterations;
    so.function_tolerance = cfg.subgraph_function_tolerance;
    so.initial_trust_region_radius = cfg.subgraph_initial_trust_region;
    // Dense Schur: the tags (and other landmarks) are eliminated onto the frame's pose and
    // extrinsic blocks, a few 6x6 systems. Dense normal Cholesky formed J^T J over all of a
    // frame's 66-246 parameters (test_13: 1017 subgraph solves 3.9 s, dense Schur 1.0 s); a
    // sparse factorisation's symbolic analysis per frame cost more still (init 12.6 s).
    so.linear_solver_type = ceres::DENSE_SCHUR;
    so.num_threads = 1;
    so.logging_type = ceres::SILENT;
    auto solve = [&] {
      ceres::Solver::Summary sum;
      ceres::Solve(so, &p, &sum);
      return sum.IsSolutionUsable();
    };
    // First with the known values fixed (a handful of new blocks: cheap, and enough for most
    // frames). If the gate fails, again with the known values entering as copies held by
    // TagSLAM's subgraph priors, so that a frame is not rejected only because an earlier
    // estimate (say a tag seen once) is still off.
    std::map<Var*, std::array<double, 7>> saved;
    for (Var* v : used) {
      p.SetManifold(v->x.data(), &manifold);
      if (!new_known.count(v)) {
        saved[v] = v->x;
        p.SetParameterBlockConstant(v->x.data());
      }
    }
    double cost = max_factor_error();
    if (!new_known.empty()) {
      solve_failed = !solve();
      cost = max_factor_error();
    }
    if (solve_failed || cost > limit) {
      const Matrix6d S_old = DiagSqrtInfo(
          c.subgraph_abs_prior_rotation_noise > 0 ? c.subgraph_abs_prior_rotation_noise : 0.1,
          c.subgraph_abs_prior_position_noise > 0 ? c.subgraph_abs_prior_position_noise : 0.1);
      for (auto& [v, x] : saved) {
        p.SetParameterBlockVariable(v->x.data());
        p.AddResidualBlock(PosePriorFactor::Create(Get(v), S_old), nullptr, v->x.data());
      }
      StopAtGate stop(max_factor_error, limit);
      if (cfg.subgraph_stop_at_gate && cfg.gate_subgraph) {
        so.update_state_every_iteration = true;  // the callback evaluates the iterate
        so.callbacks.push_back(&stop);
      }
      solve_failed = !solve();
      cost = max_factor_error();
      so.callbacks.clear();
      so.update_state_every_iteration = false;
    }
    for (auto& [v, x] : saved) v->x = x;  // the known values stay as the graph has them
    if (solve_failed || (cfg.gate_subgraph && cost > limit)) {
      rejected[solve_failed ? "solve_failed" : "subgraph"] += static_cast<int>(new_corners.size());
      for (const Cand& cd : cand) {
        if (cd.done) cd.o->state = 2;
      }
      for (Var* v : new_known) v->known = false;
      new_corners.clear();
      rels_kept.clear();
    }
  }
  // Forget values created this frame that stayed unknown.
  for (Var* v : created) {
    if (v->known) continue;
    for (auto& m : dyn_var) {
      for (auto it = m.begin(); it != m.end();) it = it->second == v ? m.erase(it) : std::next(it);
    }
    for (auto& m : cam_frame_var) {
      for (auto it = m.begin(); it != m.end();) it = it->second == v ? m.erase(it) : std::next(it);
    }
  }
  for (const Cand& cd : cand) {
    if (cd.done && cd.o->state == 0) cd.o->state = 1;
  }
  for (const CornerFac& cf : new_corners) corners.push_back(cf);
  for (const RelFac& r : rels_kept) rels.push_back(r);
  return static_cast<int>(new_corners.size());
}

// Every accepted factor over the established values; returns the number of variables.
int TagSlam::Impl::BuildProblem(ceres::Problem* p, int* n_prior_out, int* n_meas_out,
                                bool drop_unprojectable) {
  std::set<Var*> used;
  const size_t before = corners.size();
  if (drop_unprojectable) {
    corners.erase(std::remove_if(corners.begin(), corners.end(),
                                 [&](const CornerFac& cf) { return !CornerProjects(cf); }),
                  corners.end());
  }
  if (corners.size() < before) {
    rejected["no_projection"] += static_cast<int>(before - corners.size());
    spdlog::warn("tags: {} detections do not project at the initial values; left out",
                 before - corners.size());
  }
  for (const CornerFac& cf : corners) AddCorner(p, cf, &used);
  for (const RelFac& r : rels) {
    p->AddResidualBlock(RelativePoseFactor::Create(r.D, r.S), nullptr, r.a->x.data(),
                        r.b->x.data());
    used.insert(r.a);
    used.insert(r.b);
  }
  int n_prior = 0, n_meas = 0;
  for (const PriorFac& pr : priors) {
    if (!pr.v->known) continue;
    p->AddResidualBlock(PosePriorFactor::Create(pr.T0, pr.S), nullptr, pr.v->x.data());
    used.insert(pr.v);
    ++n_prior;
  }
  for (const CoordFac& m : coords) {
    if (!m.body->known || !m.tag->known) continue;
    p->AddResidualBlock(TagCoordinateFactor::Create(m.c, m.n, m.length, m.sigma), nullptr,
                        m.body->x.data(), m.tag->x.data());
    used.insert(m.body);
    used.insert(m.tag);
    ++n_meas;
  }
  for (const DistFac& d : dists) {
    if (!d.body1->known || !d.tag1->known || !d.body2->known || !d.tag2->known) continue;
    std::vector<Var*> distinct;
    std::array<int, 4> idx;
    const std::array<Var*, 4> v = {d.body1, d.tag1, d.body2, d.tag2};
    for (int i = 0; i < 4; ++i) {
      auto it = std::find(distinct.begin(), distinct.end(), v[i]);
      idx[i] = static_cast<int>(it - distinct.begin());
      if (it == distinct.end()) distinct.push_back(v[i]);
    }
    std::vector<double*> blocks;
    for (Var* x : distinct) {
      blocks.push_back(x->x.data());
      used.insert(x);
    }
    p->AddResidualBlock(TagDistanceFactor::Create(d.c1, d.c2, d.distance, d.sigma, idx,
                                                  static_cast<int>(distinct.size())),
                        nullptr, blocks);
    ++n_meas;
  }
  for (Var* v : used) p->SetManifold(v->x.data(), &manifold);
  if (n_prior_out) *n_prior_out = n_prior;
  if (n_meas_out) *n_meas_out = n_meas;
  return static_cast<int>(used.size());
}

// A few iterations over everything established so far (TagSLAM keeps its graph optimised
// by iSAM2 after every frame; without it, values placed from single views are never
// refined and later frames fail the subgraph gate against them).
void TagSlam::Impl::Refine(int iterations) {
  ceres::Problem::Options po;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem p(po);
  if (BuildProblem(&p, nullptr, nullptr) == 0) return;
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::SPARSE_SCHUR;
  so.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  so.max_num_iterations = iterations;
  so.num_threads = cfg.threads;
  so.logging_type = ceres::SILENT;
  ChooseSchurSolver(&p, &so);
  ceres::Solver::Summary sum;
  ceres::Solve(so, &p, &sum);
}

ceres::Solver::Options TagSlam::Impl::FinalSolverOptions() const {
  ceres::Solver::Options so;
  so.minimizer_type = ceres::TRUST_REGION;
  so.trust_region_strategy_type =
      cfg.trust_region == "dogleg" ? ceres::DOGLEG : ceres::LEVENBERG_MARQUARDT;
  // Sparse Schur (Ceres picks the eliminated independent set, mostly per-frame poses): on
  // test_14 0.44 s per iteration against 0.57 s for sparse normal Cholesky; iterative
  // Schur took 2.6 s. (test_13, 2026-12-20: linear solver 0.38 s over 8 iterations against
  // 0.35 s for dense Schur and 0.48 s for sparse normal Cholesky; dense Schur took 2.4 s
  // on test_2; see ChooseSchurSolver.)
  so.linear_solver_type = ceres::SPARSE_SCHUR;
  so.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  so.max_num_iterations = cfg.max_iterations;
  so.function_tolerance = cfg.function_tolerance;
  so.gradient_tolerance = 1e-12;
  so.parameter_tolerance = 1e-12;
  so.use_nonmonotonic_steps = cfg.nonmonotonic_steps;
  so.initial_trust_region_radius = cfg.initial_trust_region;
  so.num_threads = cfg.threads;
  so.logging_type = ceres::SILENT;
  return so;
}

Status TagSlam::Impl::FinalBatch(TagSlamReport* rep) {
  ceres::Problem::Options po;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem p(po);
  int n_prior = 0, n_meas = 0;
  const int n_vars = BuildProblem(&p, &n_prior, &n_meas);
  rep->corner_factors = static_cast<int>(corners.size());
  rep->relative_factors = static_cast<int>(rels.size());
  rep->prior_factors = n_prior;
  rep->measurement_factors = n_meas;
  rep->variables = n_vars;
  if (corners.empty()) {
    std::string why;
    for (const auto& [k, n] : rejected) why += " " + k + " " + std::to_string(n);
    return Status::Error(in.dir + ": none of the " + std::to_string(detections) +
                         " detections could be used (rejected:" + (why.empty() ? " none" : why) +
                         ")");
  }

  ceres::Solver::Options so = FinalSolverOptions();
  ChooseSchurSolver(&p, &so);
  ceres::Solver::Summary sum;
  const auto t0 = std::chrono::steady_clock::now();
  ceres::Solve(so, &p, &sum);
  rep->solve_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  rep->iterations = static_cast<int>(sum.iterations.size()) - 1;
  rep->initial_cost = sum.initial_cost;
  rep->final_cost = sum.final_cost;
  rep->converged = sum.termination_type == ceres::CONVERGENCE;
  spdlog::info("tags: final batch {} iterations, cost {:.6g} -> {:.6g} ({}), {:.3f} s",
               rep->iterations, sum.initial_cost, sum.final_cost,
               ceres::TerminationTypeToString(sum.termination_type), rep->solve_s);
  spdlog::info(
      "tags: final batch time: linear solver {:.2f} s, residuals {:.2f} s, jacobians {:.2f} "
      "s, preprocessing {:.2f} s",
      sum.linear_solver_time_in_seconds, sum.residual_evaluation_time_in_seconds,
      sum.jacobian_evaluation_time_in_seconds, sum.preprocessor_time_in_seconds);
  {
    for (const auto& it : sum.iterations) {
      spdlog::debug("  it {} cost {:.8g} step {} tr {:.3g} t {:.2f}", it.iteration, it.cost,
                    it.step_is_successful, it.trust_region_radius, it.cumulative_time_in_seconds);
    }
  }
  FillSolution();
  const auto t1 = std::chrono::steady_clock::now();
  Covariances(&p, cfg.covariances, rep);
  rep->covariance_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
  return Status::Ok();
}

// Which variables the final system leaves undetermined — alone (their own information
// block is singular) or jointly (a near-zero pivot) — and, with `want_sigmas`, the marginal
// covariances of tags, static bodies and extrinsics (ComputeMarginalCovariances: one sparse
// LDL^T with the wanted blocks last; one Jacobian evaluation for both). ceres::Covariance's
// SuiteSparse QR took 2.4 s on test_14 and then failed on its rank deficiency (frames tied
// only by fake odometry), losing every sigma. A wanted block whose marginal sigma exceeds
// 1000 (m or rad) gets none.
void TagSlam::Impl::Covariances(ceres::Problem* p, bool want_sigmas, TagSlamReport* rep) {
  std::vector<std::pair<std::string, Var*>> want;
  auto variable = [p](const Var* v) {
    return v && v->known && p->HasParameterBlock(v->x.data()) &&
           !p->IsParameterBlockConstant(v->x.data());
  };
  if (want_sigmas) {
    for (size_t b = 0; b < bodies.size(); ++b) {
      if (variable(static_body_var[b])) {
        want.push_back({"body:" + bodies[b].cfg->name, static_body_var[b]});
      }
    }
    for (const auto& [id, v] : tag_var) {
      if (variable(v)) want.push_back({"tag:" + std::to_string(id), v});
    }
    for (size_t c = 0; c < cams.size(); ++c) {
      if (variable(cam_var[c])) want.push_back({"cam:" + cams[c].name, cam_var[c]});
    }
  }
  std::vector<double*> blocks;
  for (const auto& w : want) blocks.push_back(w.second->x.data());
  MarginalCovariances m;
  const Status st = ComputeMarginalCovariances(p, blocks, &m);
  if (!st.ok()) {
    rep->covariance_status = "failed: " + st.message();
    rep->unconstrained.push_back("(the final system could not be checked: " + st.message() + ")");
    return;
  }
  int without = 0;
  for (size_t i = 0; i < want.size(); ++i) {
    const std::string& name = want[i].first;
    const Matrix6d C = m.covariance[i];
    if (!C.allFinite() || C.diagonal().maxCoeff() > 1e6) {
      ++without;
      continue;
    }
    const Vector6d sd = C.diagonal().cwiseMax(0).cwiseSqrt();
    if (name.rfind("body:", 0) == 0) sigmas.static_bodies[name.substr(5)] = sd;
    if (name.rfind("tag:", 0) == 0) sigmas.tags[std::stoi(name.substr(4))] = sd;
    if (name.rfind("cam:", 0) == 0) sigmas.camera_covariances[name.substr(4)] = C;
  }
  std::map<const double*, const Var*> of;
  for (const Var& v : vars) of[v.x.data()] = &v;
  std::set<std::string> named(rep->unconstrained.begin(), rep->unconstrained.end());
  for (const double* b : m.singular_blocks) {
    const auto it = of.find(b);
    if (it != of.end() && named.insert(it->second->name).second) {
      rep->unconstrained.push_back(it->second->name);
    }
  }
  for (const double* b : m.weak_blocks) {
    const auto it = of.find(b);
    if (it != of.end() && named.insert(it->second->name).second) {
      rep->unconstrained.push_back(it->second->name + " (jointly)");
    }
  }
  rep->covariance_status = !want_sigmas             ? "not computed (tagslam.covariances: false)"
                           : m.weak_directions == 0 ? "ok"
                                                    : "ok; the system is rank deficient";
  if (without > 0) {
    rep->covariance_status += "; " + std::to_string(without) + " of " +
                              std::to_string(want.size()) + " blocks without a sigma (> 1000)";
  }
  const auto wb = of.find(m.weakest_block);
  if (m.weak_directions > 0 && wb != of.end()) {
    char buf[256];
    std::snprintf(buf, sizeof buf, "; weakest LDL^T pivot %.3g (conditional sigma ~%.3g) at %s",
                  m.weakest_pivot, m.weakest_pivot > 0 ? 1 / std::sqrt(m.weakest_pivot) : INFINITY,
                  wb->second->name.c_str());
    rep->covariance_status += buf;
    spdlog::warn(
        "tags: the final system is rank deficient ({} directions nothing determines); sigmas of "
        "the determined blocks are kept",
        m.weak_directions);
  }
}

// The final batch's cost (0.5 sum of squared whitened residuals, as Ceres reports it) with
// the variables at s; variables s lacks keep their values (counted in *kept).
int TagSlam::Impl::SetFrom(const TagSlamSolution& s) {
  int keep = 0;
  auto put = [&](Var* v, const auto& m, const auto& key) {
    if (!v || !v->known) return;
    auto it = m.find(key);
    if (it == m.end()) {
      ++keep;
      return;
    }
    Set(v, it->second);
  };
  for (size_t b = 0; b < bodies.size(); ++b) {
    const std::string& name = bodies[b].cfg->name;
    if (static_body_var[b]) {
      put(static_body_var[b], s.static_bodies, name);
      continue;
    }
    static const std::map<int64_t, Pose> kNone;
    auto it = s.dynamic_bodies.find(name);
    const auto& m = it != s.dynamic_bodies.end() ? it->second : kNone;
    for (const auto& [f, v] : dyn_var[b]) put(v, m, frames[f].t_ns);
  }
  for (const auto& [id, v] : tag_var) put(v, s.tags, id);
  for (size_t c = 0; c < cams.size(); ++c) {
    put(cam_var[c], s.cameras, cams[c].name);
    static const std::map<int64_t, Pose> kNone;
    auto it = s.camera_frames.find(cams[c].name);
    const auto& m = it != s.camera_frames.end() ? it->second : kNone;
    for (const auto& [f, v] : cam_frame_var[c]) put(v, m, frames[f].t_ns);
  }
  return keep;
}

double TagSlam::Impl::TotalCost(const TagSlamSolution& s, int* kept) {
  const KeepValues restore(this);
  const int keep = SetFrom(s);
  ceres::Problem::Options po;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem p(po);
  double cost = 0;
  if (BuildProblem(&p, nullptr, nullptr, false) > 0) {
    p.Evaluate(ceres::Problem::EvaluateOptions(), &cost, nullptr, nullptr, nullptr);
  }
  if (kept) *kept = keep;
  return cost;
}

Status TagSlam::Impl::SolveFrom(const TagSlamSolution& start, TagSlamSolution* out,
                                double* final_cost, int* iterations) {
  const KeepValues restore(this);
  SetFrom(start);
  ceres::Problem::Options po;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem p(po);
  if (BuildProblem(&p, nullptr, nullptr, false) == 0) return Status::Error("no variables to solve");
  ceres::Solver::Options so = FinalSolverOptions();
  ChooseSchurSolver(&p, &so);
  ceres::Solver::Summary sum;
  ceres::Solve(so, &p, &sum);
  if (!sum.IsSolutionUsable()) {
    return Status::Error("the solve from the given start failed: " + sum.message);
  }
  if (final_cost) *final_cost = sum.final_cost;
  if (iterations) *iterations = static_cast<int>(sum.iterations.size()) - 1;
  TagSlamSolution own = std::move(solution);
  FillSolution();
  *out = std::move(solution);
  solution = std::move(own);
  return Status::Ok();
}

void TagSlam::Impl::FillSolution() {
  solution = TagSlamSolution();
  for (size_t b = 0; b < bodies.size(); ++b) {
    const std::string& name = bodies[b].cfg->name;
    if (static_body_var[b]) {
      if (static_body_var[b]->known) solution.static_bodies[name] = Get(static_body_var[b]);
      continue;
    }
    for (const auto& [f, v] : dyn_var[b]) {
      if (v->known) solution.dynamic_bodies[name][frames[f].t_ns] = Get(v);
    }
  }
  for (const auto& [id, v] : tag_var) {
    if (v->known) solution.tags[id] = Get(v);
  }
  for (size_t c = 0; c < cams.size(); ++c) {
    if (cam_var[c]->known) solution.cameras[cams[c].name] = Get(cam_var[c]);
    for (const auto& [f, v] : cam_frame_var[c]) {
      if (v->known) solution.camera_frames[cams[c].name][frames[f].t_ns] = Get(v);
    }
  }
}

CornerStats TagSlam::Impl::Evaluate(const TagSlamSolution& s, bool complete_wiggle) const {
  CornerStats st;
  std::vector<double> err;
  auto body_pose = [&](int b, int64_t t, Pose* T) {
    const std::string& name = bodies[b].cfg->name;
    if (bodies[b].cfg->is_static) {
      auto it = s.static_bodies.find(name);
      if (it == s.static_bodies.end()) return false;
      *T = it->second;
      return true;
    }
    auto it = s.dynamic_bodies.find(name);
    if (it == s.dynamic_bodies.end()) return false;
    auto jt = it->second.find(t);
    if (jt == it->second.end()) return false;
    *T = jt->second;
    return true;
  };
  // Group by (frame, camera) so that a missing per-frame camera can be completed once.
  std::map<std::pair<int, int>, std::vector<const CornerFac*>> groups;
  for (const CornerFac& cf : corners) groups[{cf.frame, cf.cam}].push_back(&cf);
  for (const auto& [key, facs] : groups) {
    const auto [f, c] = key;
    const int64_t t = frames[f].t_ns;
    struct Item {
      const CornerFac* cf;
      Pose rig, body, tag;
    };
    std::vector<Item> items;
    for (const CornerFac* cf : facs) {
      Item it{cf, Pose(), Pose(), Pose()};
      auto tg = s.tags.find(cf->tag);
      if (!body_pose(cams[c].rig, t, &it.rig) || !body_pose(tags.at(cf->tag).body, t, &it.body) ||
          tg == s.tags.end()) {
        ++st.missing;
        continue;
      }
      it.tag = tg->second;
      items.push_back(it);
    }
    if (items.empty()) continue;
    Pose cam;
    auto sc = s.cameras.find(cams[c].name);
    auto fc = s.camera_frames.find(cams[c].name);
    bool have_frame_cam = false;
    if (cams[c].wiggle && fc != s.camera_frames.end()) {
      auto jt = fc->second.find(t);
      if (jt != fc->second.end()) {
        cam = jt->second;
        have_frame_cam = true;
      }
    }
    if (!have_frame_cam) {
      if (sc == s.cameras.end()) {
        st.missing += static_cast<int>(items.size());
        continue;
      }
      cam = sc->second;
      if (cams[c].wiggle && complete_wiggle) {
        // The per-frame camera pose that fits this frame best with the rest held at s.
        std::vector<std::array<double, 7>> held(3 * items.size());
        std::array<double, 7> xc;
        PoseToBlock(cam, xc.data());
        ceres::Problem::Options po;
        po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
        ceres::Problem p(po);
        for (size_t i = 0; i < items.size(); ++i) {
          PoseToBlock(items[i].rig, held[3 * i].data());
          PoseToBlock(items[i].body, held[3 * i + 1].data());
          PoseToBlock(items[i].tag, held[3 * i + 2].data());
          p.AddResidualBlock(new TagCornerFactor(&cams[c].model, tags.at(items[i].cf->tag).size,
                                                 items[i].cf->uv, pixel_noise),
                             nullptr, held[3 * i].data(), held[3 * i + 1].data(),
                             held[3 * i + 2].data(), xc.data());
          for (int k = 0; k < 3; ++k) p.SetParameterBlockConstant(held[3 * i + k].data());
        }
        // The wiggle prior ties the per-frame camera to the static extrinsic (held).
        std::array<double, 7> xs;
        PoseToBlock(cam, xs.data());
        p.AddResidualBlock(RelativePoseFactor::Create(
                               Pose(), DiagSqrtInfo(cams[c].wiggle_rot, cams[c].wiggle_trans)),
                           nullptr, xs.data(), xc.data());
        p.SetParameterBlockConstant(xs.data());
        p.SetManifold(xc.data(), const_cast<PoseManifold*>(&manifold));
        p.SetManifold(xs.data(), const_cast<PoseManifold*>(&manifold));
        ceres::Solver::Options so;
        so.max_num_iterations = 20;
        so.linear_solver_type = ceres::DENSE_QR;
        so.logging_type = ceres::SILENT;
        ceres::Solver::Summary sum;
        ceres::Solve(so, &p, &sum);
        cam = PoseFromBlock(xc.data());
      }
    }
    for (const Item& it : items) {
      const Pose T_cam_tag = cam.Inverse() * it.rig.Inverse() * it.body * it.tag;
      const double size = tags.at(it.cf->tag).size;
      ++st.detections;
      for (int k = 0; k < 4; ++k) {
        Eigen::Vector2d uv;
        if (!cams[c].model.Project(T_cam_tag * TagCornerFactor::Corner(k, size), &uv)) {
          uv = Eigen::Vector2d::Constant(1e6);
        }
        err.push_back((uv - it.cf->uv[k]).norm());
      }
    }
  }
  st.corners = static_cast<int>(err.size());
  if (!err.empty()) {
    double ss = 0;
    for (double e : err) ss += e * e;
    st.rms_px = std::sqrt(ss / err.size());
    st.median_px = Percentile(err, 0.5);
    st.p95_px = Percentile(err, 0.95);
    st.max_px = *std::max_element(err.begin(), err.end());
  }
  return st;
}

TagSlam::TagSlam(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
TagSlam::~TagSlam() = default;

Status TagSlam::Create(const TagSlamInputs& in, const TagSlamConfig& cfg,
                       std::unique_ptr<TagSlam>* out) {
  std::string why;
  if (!cfg.IsValid(&why)) return Status::Error(why);
  auto impl = std::make_unique<Impl>(in);
  impl->cfg = cfg;
  TS_RETURN_IF_ERROR(impl->Setup());
  out->reset(new TagSlam(std::move(impl)));
  return Status::Ok();
}

Status TagSlam::Run(TagSlamReport* rep) {
  Impl& m = *impl_;
  *rep = TagSlamReport();
  const auto t0 = std::chrono::steady_clock::now();
  ProgressBar bar("tags: initialising", m.frames.size());
  size_t next_refine = 64;
  for (size_t f = 0; f < m.frames.size(); ++f) {
    m.ProcessFrame(static_cast<int>(f), false);
    if (m.cfg.refine_iterations > 0 && m.corners.size() >= next_refine &&
        f < m.cfg.refine_until * m.frames.size()) {
      m.Refine(m.cfg.refine_iterations);
      next_refine = static_cast<size_t>(std::ceil(m.cfg.refine_growth * m.corners.size()));
    }
    bar.Update(f + 1);
  }
  bar.Finish();
  m.FillOdometryChains(false);
  // Values established later (an extrinsic calibrated, a tag discovered) can make earlier
  // detections usable: revisit frames with pending detections until nothing changes.
  for (int pass = 0; pass < 10; ++pass) {
    int added = 0;
    for (size_t f = 0; f < m.frames.size(); ++f) {
      const auto& obs = m.frames[f].obs;
      if (std::any_of(obs.begin(), obs.end(), [](const Impl::Obs& o) { return o.state == 0; })) {
        added += m.ProcessFrame(static_cast<int>(f), true);
      }
    }
    if (added == 0) break;
    spdlog::info("tags: revisit {} accepted {} more detections", pass + 1, added);
  }
  m.FillOdometryChains(true);
  for (const Impl::Frame& fr : m.frames) {
    for (const Impl::Obs& o : fr.obs) {
      if (o.state == 0) ++m.rejected["not_established"];
    }
  }
  rep->init_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  rep->frames = static_cast<int>(m.frames.size());
  rep->detections = m.detections;
  rep->accepted = static_cast<int>(m.corners.size());
  TS_RETURN_IF_ERROR(m.FinalBatch(rep));
  rep->rejected = m.rejected;
  rep->accepted = static_cast<int>(m.corners.size());
  rep->corners = m.Evaluate(m.solution, false);
  return Status::Ok();
}

const TagSlamSolution& TagSlam::solution() const { return impl_->solution; }
const TagSlamSigmas& TagSlam::sigmas() const { return impl_->sigmas; }

CornerStats TagSlam::EvaluateCorners(const TagSlamSolution& s, bool complete_wiggle) const {
  return impl_->Evaluate(s, complete_wiggle);
}

double TagSlam::TotalCost(const TagSlamSolution& s, int* kept) { return impl_->TotalCost(s, kept); }

Status TagSlam::SolveFrom(const TagSlamSolution& start, TagSlamSolution* out, double* final_cost,
                          int* iterations) {
  return impl_->SolveFrom(start, out, final_cost, iterations);
}

std::vector<TagSlam::CornerRecord> TagSlam::AcceptedDetections() const {
  std::vector<CornerRecord> out;
  for (const Impl::CornerFac& cf : impl_->corners) {
    out.push_back({impl_->frames[cf.frame].t_ns, cf.tag, cf.cam, cf.uv});
  }
  return out;
}

}  // namespace tunnelsam

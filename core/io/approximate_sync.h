// ROS 1 message_filters' ApproximateTime synchronisation policy, offline: the sets of one
// message per topic that TagSLAM (through flex_sync, a port of the same algorithm) forms
// from its detection and odometry topics with `use_approximate_sync`. Written here because
// Debian's message_filters needs roscpp message types and event plumbing for what is, on
// recorded stamps, a ~150-line algorithm; the behaviour follows message_filters 1.15:
// messages are fed in arrival order; each topic keeps a queue of at most `queue_size`
// (oldest dropped first); a set is published once no later message can form a better one
// (its span penalised by age_penalty); messages older than a published set are discarded;
// the candidate still open when the input ends is not published (as in a live node).
// Inter-message lower bounds are 0 (TagSLAM sets none).
#pragma once

#include <cstddef>
#include <cstdint>
#include <deque>
#include <vector>

namespace tunnelsam {

struct ApproximateSyncOptions {
  size_t queue_size = 100;              // per topic (TagSLAM's sync_queue_size)
  double age_penalty = 0.1;             // message_filters' default
  int64_t max_interval_ns = INT64_MAX;  // a set spans at most this (default: no bound)
};

class ApproximateTimeSync {
 public:
  ApproximateTimeSync(int topics, ApproximateSyncOptions options = {});
  // One message of `topic` with its header stamp and a caller's id (e.g. its index).
  void Add(int topic, int64_t stamp_ns, int id);
  // The published sets so far, in order: the id of each topic's message.
  const std::vector<std::vector<int>>& sets() const { return sets_; }
  int dropped() const { return dropped_; }

 private:
  struct Msg {
    int64_t stamp;
    int id;
  };
  struct Topic {
    std::deque<Msg> deque;
    std::vector<Msg> past;
    bool has_dropped = false;
    int virtual_moves = 0;
  };
  void Update();
  void MakeCandidate();
  void Publish();
  void MoveFrontToPast(int i, bool is_virtual);
  void DeleteFront(int i);
  void Recover();
  void RecoverVirtualMoves();
  // (end - candidate_end) * (1 + age_penalty) in ns, rounded as ros::Duration does.
  int64_t Penalised(int64_t end) const;

  ApproximateSyncOptions o_;
  std::vector<Topic> t_;
  std::vector<Msg> candidate_;
  int non_empty_ = 0;
  int pivot_ = -1;
  int64_t pivot_time_ = 0, candidate_start_ = 0, candidate_end_ = 0;
  std::vector<std::vector<int>> sets_;
  int dropped_ = 0;
};

}  // namespace tunnelsam

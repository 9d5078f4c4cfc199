#include "core/io/approximate_sync.h"

#include <algorithm>
#include <cassert>
#include <cmath>

namespace tunnelsam {

ApproximateTimeSync::ApproximateTimeSync(int topics, ApproximateSyncOptions options)
    : o_(options), t_(std::max(topics, 0)), candidate_(t_.size()) {}

int64_t ApproximateTimeSync::Penalised(int64_t end) const {
  return std::llround(static_cast<double>(end - candidate_end_) * (1 + o_.age_penalty));
}

void ApproximateTimeSync::Add(int topic, int64_t stamp_ns, int id) {
  if (topic < 0 || topic >= static_cast<int>(t_.size())) return;
  Topic& q = t_[topic];
  q.deque.push_back({stamp_ns, id});
  if (q.deque.size() == 1) {
    if (++non_empty_ == static_cast<int>(t_.size())) Update();
  }
  if (q.deque.size() + q.past.size() > o_.queue_size) {
    // Queue overflow: cancel the candidate search, drop this topic's oldest message.
    non_empty_ = 0;
    Recover();
    assert(!q.deque.empty());
    q.deque.pop_front();
    if (q.deque.empty()) --non_empty_;
    ++dropped_;
    q.has_dropped = true;
    if (pivot_ >= 0) {
      pivot_ = -1;
      Update();
    }
  }
}

void ApproximateTimeSync::MakeCandidate() {
  for (size_t i = 0; i < t_.size(); ++i) {
    candidate_[i] = t_[i].deque.front();
    t_[i].past.clear();  // older messages can no longer be part of a set
  }
}

void ApproximateTimeSync::MoveFrontToPast(int i, bool is_virtual) {
  Topic& q = t_[i];
  q.past.push_back(q.deque.front());
  q.deque.pop_front();
  if (q.deque.empty()) --non_empty_;
  if (is_virtual) ++q.virtual_moves;
}

void ApproximateTimeSync::DeleteFront(int i) {
  t_[i].deque.pop_front();
  if (t_[i].deque.empty()) --non_empty_;
}

void ApproximateTimeSync::Recover() {
  for (Topic& q : t_) {
    while (!q.past.empty()) {
      q.deque.push_front(q.past.back());
      q.past.pop_back();
    }
    if (!q.deque.empty()) ++non_empty_;
  }
}

void ApproximateTimeSync::RecoverVirtualMoves() {
  for (Topic& q : t_) {
    for (; q.virtual_moves > 0; --q.virtual_moves) {
      q.deque.push_front(q.past.back());
      q.past.pop_back();
    }
    if (!q.deque.empty()) ++non_empty_;
  }
}

void ApproximateTimeSync::Publish() {
  std::vector<int> ids(t_.size());
  for (size_t i = 0; i < t_.size(); ++i) ids[i] = candidate_[i].id;
  sets_.push_back(std::move(ids));
  pivot_ = -1;
  // Put the looked-at messages back and delete each topic's candidate message (the front).
  non_empty_ = 0;
  for (Topic& q : t_) {
    while (!q.past.empty()) {
      q.deque.push_front(q.past.back());
      q.past.pop_back();
    }
    assert(!q.deque.empty());
    q.deque.pop_front();
    if (!q.deque.empty()) ++non_empty_;
  }
}

void ApproximateTimeSync::Update() {
  const int n = static_cast<int>(t_.size());
  while (non_empty_ == n) {
    int start_i = 0, end_i = 0;
    for (int i = 1; i < n; ++i) {
      if (t_[i].deque.front().stamp < t_[start_i].deque.front().stamp) start_i = i;
      if (t_[i].deque.front().stamp > t_[end_i].deque.front().stamp) end_i = i;
    }
    const int64_t start = t_[start_i].deque.front().stamp, end = t_[end_i].deque.front().stamp;
    const bool end_dropped = t_[end_i].has_dropped;
    // No dropped message could have been better than the ones the other topics hold now.
    for (int i = 0; i < n; ++i) {
      if (i != end_i) t_[i].has_dropped = false;
    }
    if (pivot_ < 0) {
      if (end - start > o_.max_interval_ns || end_dropped) {
        DeleteFront(start_i);
        continue;
      }
      MakeCandidate();
      candidate_start_ = start;
      candidate_end_ = end;
      pivot_ = end_i;
      pivot_time_ = end;
      MoveFrontToPast(start_i, false);
    } else {
      if (Penalised(end) < start - candidate_start_) {  // a better candidate
        MakeCandidate();
        candidate_start_ = start;
        candidate_end_ = end;
      }
      MoveFrontToPast(start_i, false);
    }
    if (start_i == pivot_) {
      Publish();  // every candidate for this pivot seen
    } else if (Penalised(end) >= pivot_time_ - candidate_start_) {
      Publish();  // any later set contains [pivot_time, end]: already worse
    } else if (non_empty_ < n) {
      // Optimistic ("virtual") continuation of the emptied topics at the pivot time: if even
      // that cannot beat the candidate, it is optimal; if it can, wait for messages.
      for (Topic& q : t_) q.virtual_moves = 0;
      while (true) {
        int vs = 0, ve = 0;
        std::vector<int64_t> vt(n);
        for (int i = 0; i < n; ++i) {
          const Topic& q = t_[i];
          vt[i] =
              q.deque.empty() ? std::max(q.past.back().stamp, pivot_time_) : q.deque.front().stamp;
          if (vt[i] < vt[vs]) vs = i;
          if (vt[i] > vt[ve]) ve = i;
        }
        if (Penalised(vt[ve]) >= pivot_time_ - candidate_start_) {
          Publish();
          break;
        }
        if (Penalised(vt[ve]) < vt[vs] - candidate_start_) {
          non_empty_ = 0;
          RecoverVirtualMoves();
          break;
        }
        assert(vs != pivot_ && !t_[vs].deque.empty());
        MoveFrontToPast(vs, true);
      }
    }
  }
}

}  // namespace tunnelsam

// ApproximateTimeSync against hand-worked runs of message_filters' ApproximateTime policy.
#include "core/io/approximate_sync.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <tuple>
#include <vector>

namespace tunnelsam {
namespace {

using Sets = std::vector<std::vector<int>>;

// Feeds (topic, stamp) in the given arrival order; ids are per-topic indices.
Sets Synced(int topics, const std::vector<std::pair<int, int64_t>>& arrivals,
            ApproximateSyncOptions o = {}, int* dropped = nullptr) {
  ApproximateTimeSync sync(topics, o);
  std::vector<int> next(topics, 0);
  for (const auto& [topic, stamp] : arrivals) sync.Add(topic, stamp, next[topic]++);
  if (dropped) *dropped = sync.dropped();
  return sync.sets();
}

// Arrival in stamp order (what a bag recorded by receive time gives for prompt publishers).
std::vector<std::pair<int, int64_t>> ByStamp(const std::vector<std::vector<int64_t>>& stamps) {
  std::vector<std::tuple<int64_t, int, int64_t>> all;
  for (int t = 0; t < static_cast<int>(stamps.size()); ++t) {
    for (int64_t s : stamps[t]) all.emplace_back(s, t, s);
  }
  std::stable_sort(all.begin(), all.end(),
                   [](const auto& a, const auto& b) { return std::get<0>(a) < std::get<0>(b); });
  std::vector<std::pair<int, int64_t>> out;
  for (const auto& [s, t, st] : all) out.emplace_back(t, st);
  return out;
}

TEST(ApproximateSync, PairsTwoJitteredStreamsInOrderAndHoldsTheLastCandidate) {
  // Worked by hand through the policy: (0,10), (100,110), (200,190) are published as the next
  // messages prove them optimal; (300,310) is still a candidate when the input ends.
  const Sets sets = Synced(2, ByStamp({{0, 100, 200, 300}, {10, 110, 190, 310}}));
  EXPECT_EQ(sets, (Sets{{0, 0}, {1, 1}, {2, 2}}));
}

TEST(ApproximateSync, UsesEachMessageOnceWhereNearestStampWouldShareOne) {
  // test_22's pattern: the third detection (58 ms) is nearest to the second odometry message
  // (21 ms), which the second detection already took; the policy pairs it with 211 ms.
  const Sets sets = Synced(2, ByStamp({{0, 29, 58, 421, 715, 929}, {6, 21, 211, 430, 655, 919}}));
  ASSERT_GE(sets.size(), 4u);
  EXPECT_EQ(sets[0], (std::vector<int>{0, 0}));
  EXPECT_EQ(sets[1], (std::vector<int>{1, 1}));
  EXPECT_EQ(sets[2], (std::vector<int>{2, 2}));
  EXPECT_EQ(sets[3], (std::vector<int>{3, 3}));
  for (size_t i = 1; i < sets.size(); ++i) {
    for (int t = 0; t < 2; ++t) EXPECT_GT(sets[i][t], sets[i - 1][t]) << "set " << i;
  }
}

TEST(ApproximateSync, SkipsMessagesThatHaveNoPartner) {
  // Topic 2 misses the 100 ms message: (100, 100, 200) would span 100 ms, (200, 200, 200)
  // spans none, so topics 0 and 1 lose their 100 ms messages.
  const Sets sets =
      Synced(3, ByStamp({{0, 100, 200, 300, 400}, {0, 100, 200, 300, 400}, {0, 200, 300, 400}}));
  ASSERT_GE(sets.size(), 3u);
  EXPECT_EQ(sets[0], (std::vector<int>{0, 0, 0}));
  EXPECT_EQ(sets[1], (std::vector<int>{2, 2, 1}));
  EXPECT_EQ(sets[2], (std::vector<int>{3, 3, 2}));
}

TEST(ApproximateSync, DropsTheOldestMessagesWhenAQueueOverflows) {
  // Queue of 2 and topic 1 silent until 400 ms: topic 0's 0, 100 and 200 ms messages are
  // dropped; its 400 ms message pairs with topic 1's (span 0 beats 300 -> 400).
  ApproximateSyncOptions o;
  o.queue_size = 2;
  int dropped = 0;
  const Sets sets =
      Synced(2, {{0, 0}, {0, 100}, {0, 200}, {0, 300}, {0, 400}, {1, 400}}, o, &dropped);
  EXPECT_EQ(dropped, 3);
  EXPECT_EQ(sets, (Sets{{4, 0}}));
}

TEST(ApproximateSync, NothingWithoutEveryTopic) {
  EXPECT_TRUE(Synced(2, ByStamp({{0, 100, 200}, {}})).empty());
  EXPECT_TRUE(Synced(0, {}).empty());
}

}  // namespace
}  // namespace tunnelsam

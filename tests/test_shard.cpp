// How `mpirun -np N segment` splits a sequence over ranks (temporal/shard).
#include <gtest/gtest.h>

#include <algorithm>
#include <random>

#include "temporal/shard.hpp"

using namespace frontier_seg;

namespace {

// A rank's cost as the split defines it, counted frame by frame: one per frame of its block, share
// per frame of each window whose first frame lies in it.
double block_cost(std::size_t b, std::size_t e, std::size_t total, std::size_t w, double share) {
  double c = 0;
  for (std::size_t i = b; i < e; ++i) c += 1 + (i % w == 0 ? share * static_cast<double>(std::min(w, total - i)) : 0);
  return c;
}

// The least possible largest block cost, over every placement of the boundaries.
double best_max_cost(std::size_t total, std::size_t w, int ranks, double share, std::size_t from = 0) {
  if (ranks == 1) return block_cost(from, total, total, w, share);
  double best = 1e300;
  for (std::size_t e = from; e <= total; ++e)
    best = std::min(best, std::max(block_cost(from, e, total, w, share), best_max_cost(total, w, ranks - 1, share, e)));
  return best;
}

}  // namespace

TEST(Shard, TheLongerWindowsOwnerComputesFewerFrames) {
  // 160 frames, windows of 100 and 60: rank 0 clusters 100 frames, so it computes 74, not 80.
  EXPECT_EQ(balanced_bounds(160, 100, 2, 0.30), (std::vector<std::size_t>{0, 74, 160}));
  // Without clustering cost (or with windows that split evenly) the blocks are equal.
  EXPECT_EQ(balanced_bounds(160, 1, 2, 0.0), (std::vector<std::size_t>{0, 80, 160}));
  EXPECT_EQ(balanced_bounds(160, 40, 2, 0.30), (std::vector<std::size_t>{0, 80, 160}));
}

TEST(Shard, BlocksAreWithinOneFrameAndOneWindowOfTheBestSplit) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 300; ++trial) {
    const std::size_t total = 1 + rng() % 24, w = 1 + rng() % 9;
    const int ranks = 2 + static_cast<int>(rng() % 3);
    const double share = (rng() % 5) * 0.15;
    const auto b = balanced_bounds(total, w, ranks, share);
    ASSERT_EQ(b.size(), static_cast<std::size_t>(ranks) + 1);
    ASSERT_EQ(b.front(), 0u);
    ASSERT_EQ(b.back(), total);
    ASSERT_TRUE(std::is_sorted(b.begin(), b.end()));
    double worst = 0;
    for (int r = 0; r < ranks; ++r) worst = std::max(worst, block_cost(b[r], b[r + 1], total, w, share));
    EXPECT_LE(worst, best_max_cost(total, w, ranks, share) + 1 + share * static_cast<double>(w) + 1e-9)
        << "total " << total << " w " << w << " ranks " << ranks << " share " << share;
  }
}

TEST(Shard, EveryWindowHasOneOwnerAndEveryFrameOneProducer) {
  std::mt19937 rng(11);
  for (int trial = 0; trial < 300; ++trial) {
    const std::size_t total = 1 + rng() % 200, w = 1 + rng() % 50;
    const int ranks = 2 + static_cast<int>(rng() % 5);
    const double share = (rng() % 4) * 0.1;
    std::vector<int> owner(total, -1), producer(total, -1);
    for (int r = 0; r < ranks; ++r) {
      const Shard s = make_shard(total, w, r, ranks, share);
      const std::size_t end = std::min(s.end, total), end_frame = std::min(s.end_frame, total);
      for (std::size_t i = s.begin; i < end; ++i) {
        ASSERT_EQ(producer[i], -1);
        producer[i] = r;
        ASSERT_EQ(s.producer(i), r);
      }
      for (std::size_t i = s.first_frame; i < end_frame; ++i) {
        ASSERT_EQ(owner[i], -1);
        owner[i] = r;
      }
      // Owned windows are whole windows, starting inside this rank's block.
      for (int win = s.first_window; win < std::min<int>(s.end_window, static_cast<int>((total + w - 1) / w)); ++win) {
        const std::size_t f0 = static_cast<std::size_t>(win) * w;
        ASSERT_GE(f0, s.begin);
        ASSERT_LT(f0, end);
      }
    }
    for (std::size_t i = 0; i < total; ++i) {
      ASSERT_NE(owner[i], -1) << "frame " << i << " has no window owner";
      ASSERT_NE(producer[i], -1) << "frame " << i << " is computed by no rank";
      ASSERT_GE(owner[i], 0);
      ASSERT_LE(owner[i], producer[i]);  // hand-over goes to an earlier rank only
    }
  }
}

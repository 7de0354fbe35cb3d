#include <gtest/gtest.h>

#include <cmath>

#include "frontier_seg/metrics.hpp"

using namespace frontier_seg;

namespace {
void add(Evaluator& e, std::vector<std::uint16_t> pred, std::vector<std::int32_t> gt) {
  ASSERT_EQ(pred.size(), gt.size());
  e.add_frame(pred.size(), pred.data(), gt.data());
}
}  // namespace

TEST(Metrics, HandComputedManyToOneWithVoid) {
  Evaluator e({"a", "b"});
  // gt 0,0,1,1,void,1 ; clusters 5,5,5,7,7,9 -> 5:{a:2,b:1}, 7:{b:1}, 9:{b:1}; the void pixel is ignored.
  add(e, {5, 5, 5, 7, 7, 9}, {0, 0, 1, 1, -1, 1});
  MetricsBlock t = e.temporal();
  EXPECT_NEAR(t.per_class[0].iou, 100.0 * 2 / 3, 1e-9);
  EXPECT_NEAR(t.per_class[1].iou, 100.0 * 2 / 3, 1e-9);
  EXPECT_NEAR(t.mIoU, 100.0 * 2 / 3, 1e-9);
  EXPECT_NEAR(t.per_class[0].acc, 100.0, 1e-9);
  EXPECT_NEAR(t.per_class[1].acc, 100.0 * 2 / 3, 1e-9);
  EXPECT_NEAR(t.mAcc, 100.0 * 5 / 6, 1e-9);
  EXPECT_NEAR(t.pixAcc, 80.0, 1e-9);
  EXPECT_NEAR(t.OSE, 0.6 * std::log(3.0), 1e-9);
  EXPECT_NEAR(t.USE, -(0.4 * std::log(2.0 / 3) + 0.2 * std::log(1.0 / 3)), 1e-9);
  EXPECT_NEAR(t.OSE_norm, t.OSE / std::log(3.0), 1e-9);
  EXPECT_NEAR(t.USE_norm, t.USE / std::log(2.0), 1e-9);
  EXPECT_EQ(t.per_class[1].pixels, 3u);
  // One frame: zero-shot equals temporal.
  MetricsBlock z = e.zeroshot();
  EXPECT_NEAR(z.mIoU, t.mIoU, 1e-9);
  EXPECT_NEAR(z.OSE, t.OSE, 1e-9);
}

TEST(Metrics, TieGoesToLowestClassAndVoidOnlyClusterIsIgnored) {
  Evaluator e({"a", "b", "c"});
  // cluster 0 overlaps b and c equally -> b; cluster 3 covers only void pixels.
  add(e, {0, 0, 3, 3, 1}, {1, 2, -1, -1, 0});
  std::vector<int> map = e.temporal_mapping();
  ASSERT_GE(map.size(), 4u);
  EXPECT_EQ(map[0], 1);
  EXPECT_EQ(map[1], 0);
  EXPECT_EQ(map[3], -1);
  MetricsBlock t = e.temporal();
  EXPECT_NEAR(t.pixAcc, 100.0 * 2 / 3, 1e-9);
  // Class c is in the ground truth but never predicted: IoU 0, and it counts in the mean.
  EXPECT_NEAR(t.per_class[2].iou, 0.0, 1e-12);
  EXPECT_NEAR(t.mIoU, (100.0 + 50.0 + 0.0) / 3, 1e-9);
}

TEST(Metrics, ClassAbsentFromGroundTruthIsNotAveraged) {
  Evaluator e({"a", "b", "c"});
  add(e, {0, 0, 1}, {0, 0, 1});
  MetricsBlock t = e.temporal();
  EXPECT_NEAR(t.mIoU, 100.0, 1e-9);  // c has no pixels: excluded
  EXPECT_EQ(t.per_class[2].pixels, 0u);
}

TEST(Metrics, TemporalAndZeroShotDiffer) {
  Evaluator e({"a", "b"});
  // The cluster ids swap meaning between frames: one sequence-wide mapping cannot fit both.
  add(e, {0, 0, 1, 1}, {0, 0, 1, 1});
  add(e, {1, 1, 0, 0}, {0, 0, 1, 1});
  add(e, {0, 0, 1, 1}, {0, 0, 1, 1});
  MetricsBlock z = e.zeroshot(), t = e.temporal();
  EXPECT_NEAR(z.mIoU, 100.0, 1e-9);
  EXPECT_NEAR(t.pixAcc, 100.0 * 8 / 12, 1e-9);
  EXPECT_LT(t.mIoU, z.mIoU);
  // Flicker: frame 2 changes all 4 stable pixels, frame 3 changes them back -> 8 of 8 (temporal),
  // while per-frame mappings keep the mapped label stable -> 0.
  EXPECT_NEAR(t.flicker, 1.0, 1e-12);
  EXPECT_NEAR(z.flicker, 0.0, 1e-12);
}

TEST(Metrics, FlickerCountsOnlyGroundTruthStablePixels) {
  Evaluator e({"a", "b"});
  add(e, {0, 0, 1, 1}, {0, 0, 1, 1});
  add(e, {0, 1, 1, 1}, {0, 0, 1, 0});  // pixel 3's gt changed: not counted; pixel 1 flips 0->1
  MetricsBlock t = e.temporal();
  EXPECT_NEAR(t.flicker, 1.0 / 3, 1e-12);
}

TEST(Metrics, HungarianIsOneToOne) {
  Evaluator e({"a", "b"}, Matching::Hungarian);
  // Clusters 0 and 1 both lie mostly on class a; cluster 2 on b.
  add(e, {0, 0, 0, 1, 1, 2, 2}, {0, 0, 0, 0, 0, 1, 1});
  std::vector<int> map = e.temporal_mapping();
  EXPECT_EQ(map[0], 0);
  EXPECT_EQ(map[1], -1);  // unmatched: its pixels count as wrong
  EXPECT_EQ(map[2], 1);
  MetricsBlock t = e.temporal();
  EXPECT_NEAR(t.pixAcc, 100.0 * 5 / 7, 1e-9);
  EXPECT_NEAR(t.per_class[0].iou, 60.0, 1e-9);
  EXPECT_EQ(t.confusion[0 * 3 + 2], 2u);  // class a -> unmatched column
}

TEST(Metrics, MatchClustersMajorityDirect) {
  const std::uint64_t overlap[] = {1, 5, 0, /**/ 0, 0, 0, /**/ 4, 4, 1};
  std::vector<int> m = match_clusters(3, 3, overlap, Matching::Majority);
  EXPECT_EQ(m, (std::vector<int>{1, -1, 0}));
}

#include <gtest/gtest.h>

#include "frontier_seg/error.hpp"
#include "temporal/window.hpp"

using namespace frontier_seg;

namespace {
WindowResult sample() {
  WindowResult w;
  w.window = 3;
  w.dim = 2;
  w.local_k = 4;
  FrameRecord f;
  f.index = 7;
  f.input = "a/b.png";
  f.name = "b";
  f.width = 10;
  f.height = 8;
  f.sp_pixels = {40, 40};
  f.sp_segment = {0, 0};
  f.n_segments = 1;
  w.frames.push_back(f);
  w.descriptors = {0.5f, -1.0f};
  w.seg_pixels = {80};
  return w;
}
}  // namespace

TEST(WindowResult, RoundTrip) {
  WindowResult w = sample();
  WindowResult r = deserialize_window(serialize(w), "x.bin");
  EXPECT_EQ(r.window, 3);
  EXPECT_EQ(r.frames.at(0).input, "a/b.png");
  EXPECT_EQ(r.frames.at(0).sp_segment, w.frames[0].sp_segment);
  EXPECT_EQ(r.descriptors, w.descriptors);
  EXPECT_EQ(r.seg_pixels, w.seg_pixels);
}

TEST(WindowResult, EveryTruncationIsRejected) {
  const std::string b = serialize(sample());
  for (std::size_t n = 0; n < b.size(); ++n) EXPECT_THROW(deserialize_window(b.substr(0, n), "x.bin"), Error) << n;
  std::string bad = b;
  bad[0] = 'X';
  EXPECT_THROW(deserialize_window(bad, "x.bin"), Error);
}

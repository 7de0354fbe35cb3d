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

TEST(FrameFeatures, RoundTripAndEveryTruncationIsRejected) {
  FrameFeatures f;
  f.rec.index = 15;
  f.rec.input = "v.mp4#15";
  f.rec.name = "v_000015";
  f.rec.width = 640;
  f.rec.height = 480;
  f.rec.sp_pixels = {30, 50};
  f.dim = 3;
  f.pooled = {1, 2, 3, 4, 5, 6};
  f.cls = {0.5f, 0.25f, 0.125f};
  const std::string b = serialize(f);
  FrameFeatures r = deserialize_frame(b, "15.bin");
  EXPECT_EQ(r.rec.index, 15u);
  EXPECT_EQ(r.rec.input, f.rec.input);
  EXPECT_EQ(r.rec.name, f.rec.name);
  EXPECT_EQ(r.rec.width, 640);
  EXPECT_EQ(r.rec.sp_pixels, f.rec.sp_pixels);
  EXPECT_EQ(r.pooled, f.pooled);
  EXPECT_EQ(r.cls, f.cls);
  EXPECT_TRUE(r.registers.empty());
  for (std::size_t n = 0; n < b.size(); ++n) EXPECT_THROW(deserialize_frame(b.substr(0, n), "15.bin"), Error) << n;
  // A window file is not a frame file, and pooled rows must match the superpixels.
  EXPECT_THROW(deserialize_frame(serialize(sample()), "15.bin"), Error);
  f.pooled.pop_back();
  try {
    deserialize_frame(serialize(f), "15.bin");
    FAIL() << "short pooled rows accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.file(), "15.bin");
    EXPECT_NE(std::string(e.what()).find("sizes"), std::string::npos) << e.what();
  }
}

// The online segmenter: every frame emitted exactly once, in order, one window after it arrived;
// bounded state; deterministic under a seed; labels consistent across windows.
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "demo/synthetic.hpp"
#include "frontier_seg/error.hpp"
#include "frontier_seg/online.hpp"
#include "io/image_convert.hpp"
#include "test_util.hpp"

using namespace frontier_seg;
namespace fs = std::filesystem;

namespace {

PipelineParams online_params() { return fst::small_params(3, 12, 8); }

std::vector<cv::Mat> frames(const fst::TempDir& t, int n) { return fst::demo_frames(t / "demo", n, 9); }

std::vector<EmittedFrame> run_all(const std::vector<cv::Mat>& f, const PipelineParams& p, std::vector<std::size_t>* state = nullptr,
                                  std::vector<std::size_t>* emitted_at = nullptr, const OnlineParams& op = {}) {
  auto bb = make_backbone(BackboneOptions{});
  OnlineSegmenter os(p, *bb, op);
  std::vector<EmittedFrame> all;
  for (std::size_t i = 0; i < f.size(); ++i) {
    for (auto& e : os.push(view_of(f[i], PixelFormat::BGR8))) {
      if (emitted_at) emitted_at->push_back(i);
      all.push_back(std::move(e));
    }
    if (state) state->push_back(os.state_bytes());
    EXPECT_LE(os.clusters(), p.k_global);
  }
  for (auto& e : os.flush()) {
    if (emitted_at) emitted_at->push_back(f.size());
    all.push_back(std::move(e));
  }
  return all;
}

}  // namespace

TEST(Online, EachFrameEmittedOnceInOrderAfterItsCommitDelay) {
  fst::TempDir t;
  auto f = frames(t, 11);
  for (int delay : {0, 1, 2}) {
    OnlineParams op;
    op.commit_delay = delay;
    std::vector<std::size_t> at;
    auto out = run_all(f, online_params(), nullptr, &at, op);
    ASSERT_EQ(out.size(), 11u);
    const std::size_t window = static_cast<std::size_t>(online_params().window);
    for (std::size_t i = 0; i < out.size(); ++i) {
      EXPECT_EQ(out[i].index, i);
      // A frame's labels come once its window and the next `delay` windows have been taken in
      // (at the end of the stream, all at once).
      const std::size_t ready = std::min<std::size_t>(f.size(), (i / window + 1 + static_cast<std::size_t>(delay)) * window);
      EXPECT_EQ(at[i], ready == f.size() ? f.size() : ready - 1) << "frame " << i << ", delay " << delay;
      EXPECT_EQ(out[i].labels.width, 160);
      for (auto l : out[i].labels.labels) ASSERT_LT(l, 8);
    }
  }
}

TEST(Online, StateIsBoundedAndDoesNotGrowWithTheStream) {
  fst::TempDir t;
  auto f = frames(t, 4);
  std::vector<cv::Mat> longer;
  for (int r = 0; r < 8; ++r) longer.insert(longer.end(), f.begin(), f.end());  // 32 frames
  for (const char* update : {"mean", "reservoir"}) {
    std::vector<std::size_t> state;
    OnlineParams op;
    op.update = update;
    op.reservoir = 60;  // reached within the first windows: the state must stop growing there
    run_all(longer, online_params(), &state, nullptr, op);
    std::size_t early = 0, late = 0;
    for (std::size_t i = 0; i < 9; ++i) early = std::max(early, state[i]);
    for (std::size_t i = 20; i < state.size(); ++i) late = std::max(late, state[i]);
    EXPECT_LE(late, early + early / 5) << update << ": state grew from " << early << " to " << late << " bytes";
  }
}

TEST(Online, DeterministicUnderSeed) {
  fst::TempDir t;
  auto f = frames(t, 7);
  for (const char* update : {"mean", "reservoir"}) {
    OnlineParams op;
    op.update = update;
    auto a = run_all(f, online_params(), nullptr, nullptr, op), b = run_all(f, online_params(), nullptr, nullptr, op);
    ASSERT_EQ(a.size(), b.size());
    for (std::size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i].labels.labels, b[i].labels.labels) << update;
  }
}

TEST(Online, RepeatedSceneKeepsItsLabelsAcrossWindows) {
  // The same frame in every window: the persistent bank must give it (almost) the same labels.
  fst::TempDir t;
  auto f = frames(t, 1);
  std::vector<cv::Mat> same(9, f[0]);
  for (const char* update : {"mean", "reservoir"}) {
    OnlineParams op;
    op.update = update;
    auto out = run_all(same, online_params(), nullptr, nullptr, op);
    std::size_t agree = 0;
    for (std::size_t p = 0; p < out[0].labels.labels.size(); ++p) agree += out[0].labels.labels[p] == out[8].labels.labels[p];
    EXPECT_GT(static_cast<double>(agree) / out[0].labels.labels.size(), 0.9) << update;
  }
}

TEST(Online, TerrainThatAppearsLaterGetsItsOwnClusters) {
  // Two windows of one scene, then the same scene with inverted colours (new "terrain"): with room
  // left in the bank the new terrain must take new ids instead of being merged into the old ones.
  fst::TempDir t;
  auto f = frames(t, 6);
  std::vector<cv::Mat> stream(f);
  for (const cv::Mat& m : f) stream.push_back(cv::Scalar(255, 255, 255) - m);
  PipelineParams p = online_params();
  for (const char* update : {"mean", "reservoir"}) {
    SCOPED_TRACE(update);
    OnlineParams op;
    op.update = update;
    op.initial_fraction = 0.5;
    auto bb = make_backbone(BackboneOptions{});
    OnlineSegmenter os(p, *bb, op);
    std::vector<EmittedFrame> out;
    int after_first_scene = 0;
    for (std::size_t i = 0; i < stream.size(); ++i) {
      for (auto& e : os.push(view_of(stream[i], PixelFormat::BGR8))) out.push_back(std::move(e));
      if (i == 5) after_first_scene = os.clusters();
    }
    for (auto& e : os.flush()) out.push_back(std::move(e));
    ASSERT_EQ(out.size(), 12u);
    EXPECT_GE(after_first_scene, 4);  // the first window opens half of K = 8
    ASSERT_LT(after_first_scene, p.k_global);
    EXPECT_GT(os.clusters(), after_first_scene);
    EXPECT_LE(os.clusters(), p.k_global);
    std::size_t new_ids = 0, total = 0;
    for (std::size_t i = 6; i < 12; ++i)
      for (auto l : out[i].labels.labels) {
        new_ids += l >= after_first_scene;
        ++total;
      }
    EXPECT_GT(static_cast<double>(new_ids) / total, 0.5) << "the inverted scene was mostly merged into the old clusters";
  }
}

TEST(Online, RejectsBadParameters) {
  auto bb = make_backbone(BackboneOptions{});
  PipelineParams p = online_params();
  OnlineParams op;
  op.reservoir = 0;
  EXPECT_THROW(OnlineSegmenter(p, *bb, op), Error);
  op = OnlineParams{};
  op.commit_delay = -1;
  EXPECT_THROW(OnlineSegmenter(p, *bb, op), Error);
  op = OnlineParams{};
  op.update = "lloyd";
  EXPECT_THROW(OnlineSegmenter(p, *bb, op), Error);

  p.per_frame = true;
  EXPECT_THROW(OnlineSegmenter(p, *bb), Error);
}

TEST(RunSegment, OnlineModeWritesTheSameOutputsAndAVideo) {
  fst::TempDir t;
  DemoVideo v = render_demo_video(t / "demo", 7, 160, 120, 2);
  SegmentJob job;
  job.input = v.frames_dir;
  job.outdir = t / "out";
  job.params = online_params();
  job.online = true;
  job.overlay = true;
  job.video = t / "out/overlay.mp4";
  job.side_by_side = true;
  std::size_t written = 0;
  job.on_frame_written = [&](std::size_t, double latency) {
    ++written;
    EXPECT_GE(latency, 0.0);
  };
  SegmentSummary s = run_segment(job);
  EXPECT_EQ(s.frames, 7u);
  EXPECT_EQ(written, 7u);
  EXPECT_TRUE(fs::exists(t / "out/run.json"));
  EXPECT_TRUE(fs::exists(t / "out/labels/0006.png"));
  EXPECT_TRUE(fs::exists(t / "out/overlay/0006.jpg"));
  {
    std::ifstream in(t / "out/run.json");
    const nlohmann::json r = nlohmann::json::parse(in);
    EXPECT_EQ(r.at("mode"), "online");
    EXPECT_EQ(r.at("online").at("update"), "mean");  // the default, recorded
    EXPECT_EQ(r.at("online").at("commit_delay"), 1);
  }
  cv::VideoCapture cap(t / "out/overlay.mp4");
  ASSERT_TRUE(cap.isOpened());
  EXPECT_EQ(static_cast<int>(cap.get(cv::CAP_PROP_FRAME_WIDTH)), 320);  // side by side
  int n = 0;
  cv::Mat m;
  while (cap.read(m)) ++n;
  EXPECT_EQ(n, 7);
}

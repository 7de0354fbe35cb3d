// The online segmenter: every frame emitted exactly once, in order, one window after it arrived;
// bounded state; deterministic under a seed; labels consistent across windows.
#include <gtest/gtest.h>

#include <fstream>
#include <random>
#include <set>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "demo/synthetic.hpp"
#include "frontier_seg/error.hpp"
#include "frontier_seg/online.hpp"
#include "io/image_convert.hpp"
#include "temporal/online_bank.hpp"
#include "test_util.hpp"

using namespace frontier_seg;
namespace fs = std::filesystem;

namespace {

PipelineParams online_params() { return fst::small_params(3, 12, 8); }

std::vector<cv::Mat> frames(const fst::TempDir& t, int n) { return fst::demo_frames(t / "demo", n, 9); }

std::vector<EmittedFrame> run_all(const std::vector<cv::Mat>& f, const PipelineParams& p, std::vector<std::size_t>* state = nullptr,
                                  std::vector<std::size_t>* emitted_at = nullptr, const OnlineParams& op = {}, int* ids = nullptr) {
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
  if (ids) *ids = os.ids_issued();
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
    int ids = 0;
    auto out = run_all(f, online_params(), nullptr, &at, op, &ids);
    ASSERT_EQ(out.size(), 11u);
    ASSERT_GE(ids, 1);
    const std::size_t window = static_cast<std::size_t>(online_params().window);
    for (std::size_t i = 0; i < out.size(); ++i) {
      EXPECT_EQ(out[i].index, i);
      // A frame's labels come once its window and the next `delay` windows have been taken in
      // (at the end of the stream, all at once).
      const std::size_t ready = std::min<std::size_t>(f.size(), (i / window + 1 + static_cast<std::size_t>(delay)) * window);
      EXPECT_EQ(at[i], ready == f.size() ? f.size() : ready - 1) << "frame " << i << ", delay " << delay;
      EXPECT_EQ(out[i].labels.width, 160);
      for (auto l : out[i].labels.labels) ASSERT_LT(l, ids);  // ids retired by merges included: may pass K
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

TEST(OnlineBank, AFullBankMergesItsClosestPairsForNewTerrainAndRetiresTheirIds) {
  // K = 4 in 2-D: two close pairs of tight blobs fill the bank; two far blobs that come later
  // must get new ids (4, 5) by merging each close pair into one id, and the merged-away ids must
  // never be handed out again. The same windows once more change nothing (no churn); with
  // merges 0 the far blobs can only join old ids.
  const float centres[6][2] = {{0, 0}, {1, 0}, {10, 0}, {11, 0}, {0, 30}, {30, 30}};
  std::mt19937 g(5);
  std::normal_distribution<float> noise(0.f, 0.05f);
  auto window = [&](std::initializer_list<int> blobs, std::vector<float>& x, std::vector<std::uint32_t>& px, std::vector<int>& blob) {
    x.clear();
    px.clear();
    blob.clear();
    for (int b : blobs)
      for (int i = 0; i < 12; ++i) {
        x.push_back(centres[b][0] + noise(g));
        x.push_back(centres[b][1] + noise(g));
        px.push_back(100);
        blob.push_back(b);
      }
  };
  for (int merges : {4, 0}) {
    SCOPED_TRACE("merges " + std::to_string(merges));
    OnlineParams op;
    op.initial_fraction = 1.0f;
    op.merges = merges;
    op.novelty = 25;  // tight 2-D blobs: 7 sigma, so that only the far blobs are new terrain
    OnlineBank bank(4, 2, op, 3);
    std::vector<float> x;
    std::vector<std::uint32_t> px;
    std::vector<int> blob;
    window({0, 1, 2, 3}, x, px, blob);
    bank.absorb(px.size(), x.data(), px.data());
    bank.absorb(px.size(), x.data(), px.data());
    const std::vector<std::int32_t> before = bank.label(px.size(), x.data());
    EXPECT_EQ(bank.clusters(), 4);
    EXPECT_EQ(bank.ids_issued(), 4);
    window({0, 1, 2, 3, 4, 5}, x, px, blob);
    bank.absorb(px.size(), x.data(), px.data());
    const std::vector<std::int32_t> after = bank.label(px.size(), x.data());
    EXPECT_LE(bank.clusters(), 4);
    std::set<std::int32_t> far, near;
    for (std::size_t i = 0; i < after.size(); ++i) (blob[i] >= 4 ? far : near).insert(after[i]);
    if (merges == 0) {
      EXPECT_EQ(bank.ids_issued(), 4);
      for (auto id : far) EXPECT_LT(id, 4);
      continue;
    }
    EXPECT_EQ(bank.ids_issued(), 6);
    EXPECT_EQ(far, (std::set<std::int32_t>{4, 5}));
    EXPECT_EQ(near.size(), 2u) << "each close pair under one id";
    for (auto id : near) EXPECT_TRUE(std::find(before.begin(), before.end(), id) != before.end()) << "a kept id is an old one";
    // Again: nothing new, so no merge and no new id; the retired ids stay retired.
    for (int again = 0; again < 3; ++again) bank.absorb(px.size(), x.data(), px.data());
    EXPECT_EQ(bank.ids_issued(), 6);
    EXPECT_EQ(bank.label(px.size(), x.data()), after);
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
  op.merges = -1;
  EXPECT_THROW(OnlineSegmenter(p, *bb, op), Error);
  op = OnlineParams{};
  op.update = "lloyd";
  EXPECT_THROW(OnlineSegmenter(p, *bb, op), Error);
  op = OnlineParams{};
  op.seeding_trials = kMaxSeedingTrials + 1;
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

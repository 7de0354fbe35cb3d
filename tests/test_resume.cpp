// Interrupt and resume: a run stopped mid-way continues from its cached windows and produces
// exactly the labels of an uninterrupted run.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include "demo/synthetic.hpp"
#include "frontier_seg/error.hpp"
#include "frontier_seg/segmenter.hpp"
#include "test_util.hpp"

using namespace frontier_seg;
namespace fs = std::filesystem;

namespace {
SegmentJob job_for(const std::string& input, const std::string& out) {
  SegmentJob j;
  j.input = input;
  j.outdir = out;
  j.params = fst::small_params(4, 12, 6);
  j.params.n_init = 3;
  return j;
}
}  // namespace

TEST(Resume, InterruptedRunResumesToIdenticalLabels) {
  fst::TempDir t;
  DemoVideo v = render_demo_video(t / "demo", 14, 160, 120, 5);
  SegmentJob ref = job_for(v.frames_dir, t / "ref");
  run_segment(ref);

  SegmentJob job = job_for(v.frames_dir, t / "cut");
  Callbacks cb;
  int calls = 0;
  cb.should_abort = [&] { return ++calls > 10; };  // stops during the third window
  try {
    run_segment(job, cb);
    FAIL() << "expected an interruption";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Interrupted);
    EXPECT_NE(std::string(e.what()).find("--resume"), std::string::npos) << e.what();
  }
  EXPECT_TRUE(fs::exists(t / "cut/cache/windows/window_000001.bin"));
  EXPECT_FALSE(fs::exists(t / "cut/run.json"));

  job.resume = true;
  std::vector<std::string> logs;
  Callbacks quiet;
  quiet.log = [&](LogLevel, const std::string& m) { logs.push_back(m); };
  SegmentSummary s = run_segment(job, quiet);
  EXPECT_EQ(s.resumed_windows, 2u);
  EXPECT_EQ(s.frames, 14u);
  for (const auto& e : fs::directory_iterator(t / "ref/labels")) {
    cv::Mat a = cv::imread(e.path().string(), cv::IMREAD_UNCHANGED);
    cv::Mat b = cv::imread((t / "cut/labels/") + e.path().filename().string(), cv::IMREAD_UNCHANGED);
    ASSERT_FALSE(b.empty()) << e.path();
    EXPECT_EQ(cv::countNonZero(a != b), 0) << e.path().filename();
  }
}

TEST(Resume, RefusesACacheOfOtherParameters) {
  fst::TempDir t;
  DemoVideo v = render_demo_video(t / "demo", 6, 160, 120, 5);
  SegmentJob job = job_for(v.frames_dir, t / "out");
  job.keep_cache = true;
  run_segment(job);
  job.resume = true;
  job.params.k_global = 5;
  EXPECT_THROW(run_segment(job), Error);
  SegmentJob fresh = job_for(v.frames_dir, t / "none");
  fresh.resume = true;
  EXPECT_THROW(run_segment(fresh), Error);
}

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <thread>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "common/stage_worker.hpp"
#include "common/threads.hpp"
#include "demo/synthetic.hpp"
#include "frontier_seg/error.hpp"
#include "frontier_seg/segmenter.hpp"
#include "io/image_convert.hpp"
#include "io/label_io.hpp"
#include "test_util.hpp"

using namespace frontier_seg;
namespace fs = std::filesystem;

namespace {

PipelineParams small_params() { return fst::small_params(4, 12, 6); }

std::vector<cv::Mat> demo_frames(const fst::TempDir& t, int n) { return fst::demo_frames(t / "demo", n, 3); }

std::vector<LabelMap> segment(const std::vector<cv::Mat>& frames, const PipelineParams& p, const std::string& cache) {
  auto bb = make_backbone(BackboneOptions{});
  Segmenter s(p, *bb, cache);
  for (const auto& f : frames) s.add_frame(view_of(f, PixelFormat::BGR8));
  s.finish();
  std::vector<LabelMap> out;
  for (std::size_t i = 0; i < s.frames(); ++i) out.push_back(s.labels(i));
  return out;
}

// Frame by frame, the same label pixels.
void expect_same_labels(const std::vector<LabelMap>& a, const std::vector<LabelMap>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i].labels, b[i].labels) << "frame " << i;
}

}  // namespace

TEST(Segmenter, LabelsInRangeAtOriginalSizeWithMixedSizes) {
  fst::TempDir t;
  std::vector<cv::Mat> frames = demo_frames(t, 10);
  cv::resize(frames[3], frames[3], cv::Size(200, 90));  // a frame of another size mid-sequence
  PipelineParams p = small_params();
  auto bb = make_backbone(BackboneOptions{});
  Segmenter s(p, *bb, t / "cache");
  for (const auto& f : frames) s.add_frame(view_of(f, PixelFormat::BGR8));
  s.finish();
  ASSERT_EQ(s.frames(), 10u);
  EXPECT_LE(s.clusters(), p.k_global);
  std::uint64_t total = 0;
  for (auto c : s.cluster_sizes()) total += c;
  EXPECT_EQ(total, 10u * 128 * 128);
  for (std::size_t i = 0; i < 10; ++i) {
    LabelMap lm = s.labels(i);
    EXPECT_EQ(lm.width, frames[i].cols);
    EXPECT_EQ(lm.height, frames[i].rows);
    for (auto l : lm.labels) ASSERT_LT(l, p.k_global);
  }
  // Window results are cached as files: the map/reduce boundary.
  EXPECT_TRUE(fs::exists(t / "cache/windows/window_000002.bin"));
}

TEST(Segmenter, DeterministicUnderSeed) {
  fst::TempDir t;
  std::vector<cv::Mat> frames = demo_frames(t, 8);
  PipelineParams p = small_params();
  auto a = segment(frames, p, t / "c1");
  auto b = segment(frames, p, t / "c2");
  expect_same_labels(a, b);
  p.seed = 99;
  auto c = segment(frames, p, t / "c3");
  bool differ = false;
  for (std::size_t i = 0; i < a.size(); ++i) differ |= a[i].labels != c[i].labels;
  EXPECT_TRUE(differ);
}

TEST(Segmenter, StageOverlapGivesTheSameLabels) {
  // SLICO on the helper thread beside the backbone must not change a single label.
  fst::TempDir t;
  std::vector<cv::Mat> frames = demo_frames(t, 6);
  set_threads(2);
  PipelineParams p = small_params();
  p.overlap_stages = 0;
  auto serial = segment(frames, p, t / "c1");
  p.overlap_stages = 1;
  expect_same_labels(serial, segment(frames, p, t / "c2"));
  p.overlap_stages = 2;
  EXPECT_THROW(validate(p), Error);
}

TEST(Segmenter, PipelinedPoolingSurvivesAThreadChangeMidRun) {
  // With stage overlap a frame waits for its pooling until the next frame's backbone runs; a
  // thread count that drops to 1 mid-run (a library user's set_threads) must still append every
  // frame in order, with the labels of the serial run.
  fst::TempDir t;
  std::vector<cv::Mat> frames = demo_frames(t, 7);
  PipelineParams p = small_params();
  set_threads(1);
  auto serial = segment(frames, p, t / "c1");
  auto bb = make_backbone(BackboneOptions{});
  p.overlap_stages = 1;
  Segmenter s(p, *bb, t / "c2");
  for (std::size_t i = 0; i < frames.size(); ++i) {
    set_threads(i < 3 || i == 5 ? 2 : 1);
    s.add_frame(view_of(frames[i], PixelFormat::BGR8));
    EXPECT_EQ(s.frames(), i + 1);
  }
  s.finish();
  set_threads(2);
  std::vector<LabelMap> got;
  for (std::size_t i = 0; i < s.frames(); ++i) got.push_back(s.labels(i));
  expect_same_labels(serial, got);
}

TEST(Segmenter, ThreadCountDoesNotChangeTheLabels) {
  fst::TempDir t;
  std::vector<cv::Mat> frames = demo_frames(t, 6);
  PipelineParams p = small_params();
  set_threads(1);
  auto one = segment(frames, p, t / "c1");
  set_threads(2);
  expect_same_labels(one, segment(frames, p, t / "c2"));
}

// --threads 0 in a container: the cgroup's CPU quota, v2 and v1 layouts, read from a fake root.
TEST(Threads, CgroupCpuQuotaOfBothLayoutsAndTheirParents) {
  fst::TempDir tmp;
  const std::filesystem::path root = std::filesystem::path(tmp.path()) / "root";
  auto put = [&](const std::string& rel, const std::string& text) {
    std::filesystem::create_directories((root / rel).parent_path());
    std::ofstream(root / rel) << text;
  };
  std::filesystem::remove_all(root);
  EXPECT_EQ(cgroup_cpu_quota(root.string()), 0);  // nothing readable: no quota
  // v2 (Kubernetes): 1.5 CPUs on the container rounds up to 2, its pod's 1 CPU wins.
  put("proc/self/cgroup", "0::/kubepods/pod1/ctr\n");
  put("sys/fs/cgroup/kubepods/pod1/ctr/cpu.max", "150000 100000\n");
  EXPECT_EQ(cgroup_cpu_quota(root.string()), 2);
  put("sys/fs/cgroup/kubepods/cpu.max", "100000 100000\n");
  EXPECT_EQ(cgroup_cpu_quota(root.string()), 1);
  put("sys/fs/cgroup/kubepods/cpu.max", "max 100000\n");
  put("sys/fs/cgroup/kubepods/pod1/ctr/cpu.max", "max 100000\n");
  EXPECT_EQ(cgroup_cpu_quota(root.string()), 0);
  std::filesystem::remove_all(root);
  // v1 inside a container (no cgroup namespace): the host's path in /proc/self/cgroup, the limit
  // on the mount's own files; docker --cpus 0.5 is 1 CPU, no quota (-1) none.
  put("proc/self/cgroup", "12:memory:/docker/abc\n4:cpu,cpuacct:/docker/abc\n0::/\n");
  put("sys/fs/cgroup/cpu,cpuacct/cpu.cfs_quota_us", "50000\n");
  put("sys/fs/cgroup/cpu,cpuacct/cpu.cfs_period_us", "100000\n");
  EXPECT_EQ(cgroup_cpu_quota(root.string()), 1);
  put("sys/fs/cgroup/cpu,cpuacct/cpu.cfs_quota_us", "-1\n");
  EXPECT_EQ(cgroup_cpu_quota(root.string()), 0);
  put("sys/fs/cgroup/cpu,cpuacct/docker/abc/cpu.cfs_quota_us", "300000\n");
  put("sys/fs/cgroup/cpu,cpuacct/docker/abc/cpu.cfs_period_us", "100000\n");
  EXPECT_EQ(cgroup_cpu_quota(root.string()), 3);
  put("sys/fs/cgroup/cpu,cpuacct/cpu.cfs_quota_us", "garbage\n");
  EXPECT_EQ(cgroup_cpu_quota(root.string()), 3);  // an unreadable file is no limit, not a crash
  const int cores = available_cores();
  EXPECT_GE(cores, 1);
  EXPECT_LE(cores, static_cast<int>(std::max(1u, std::thread::hardware_concurrency())));
}

TEST(StageWorker, RunsJobsInOrderAndRethrows) {
  StageWorker w;
  std::vector<int> seen;
  for (int i = 0; i < 50; ++i) {
    w.submit([&seen, i] { seen.push_back(i); });
    w.wait();
  }
  ASSERT_EQ(seen.size(), 50u);
  for (int i = 0; i < 50; ++i) EXPECT_EQ(seen[static_cast<std::size_t>(i)], i);
  w.submit([] { throw Error(ErrorKind::Input, "frame.png", "cannot decode"); });
  try {
    w.wait();
    FAIL() << "the job's exception was not rethrown";
  } catch (const Error& e) {
    EXPECT_EQ(e.file(), "frame.png");
  }
  w.wait();  // the error is reported once
  w.submit([&seen] { seen.push_back(99); });
  w.wait();
  EXPECT_EQ(seen.back(), 99);
}

TEST(Segmenter, TemporalLabelsAreConsistentAcrossFrames) {
  // A static scene: identical frames in one window get identical labels; across windows (whose
  // local clusterings differ) the global stage still gives almost every pixel the same label.
  fst::TempDir t;
  std::vector<cv::Mat> frames = demo_frames(t, 1);
  std::vector<cv::Mat> same(8, frames[0]);
  auto l = segment(same, small_params(), t / "c");
  for (std::size_t i = 1; i < 4; ++i) EXPECT_EQ(l[i].labels, l[0].labels);
  std::size_t agree = 0;
  for (std::size_t p = 0; p < l[0].labels.size(); ++p) agree += l[0].labels[p] == l[7].labels[p];
  EXPECT_GT(static_cast<double>(agree) / l[0].labels.size(), 0.9);
}

TEST(Segmenter, PerFrameBaseline) {
  fst::TempDir t;
  std::vector<cv::Mat> frames = demo_frames(t, 3);
  PipelineParams p = small_params();
  p.per_frame = true;
  auto l = segment(frames, p, t / "c");
  ASSERT_EQ(l.size(), 3u);
  for (const auto& m : l) {
    std::set<int> used(m.labels.begin(), m.labels.end());
    EXPECT_LE(used.size(), 6u);
    EXPECT_GE(used.size(), 2u);
  }
}

TEST(Segmenter, InvalidParametersAreRejected) {
  auto bb = make_backbone(BackboneOptions{});
  for (int which = 0; which < 5; ++which) {
    PipelineParams p;
    if (which == 0) p.k_local = 0;
    if (which == 1) p.k_global = -1;
    if (which == 2) p.window = 0;
    if (which == 3) p.superpixels.size = 0;
    if (which == 4) p.superpixels.region_size = 0;
    EXPECT_THROW(Segmenter(p, *bb, "/tmp/unused-fs-cache"), Error) << which;
  }
}

TEST(RunSegment, OutputsRunJsonAndNamesFromListWithCollisions) {
  fst::TempDir t;
  std::vector<cv::Mat> frames = demo_frames(t, 4);
  std::ofstream list(t / "list.txt");
  for (int i = 0; i < 4; ++i) {
    const std::string p = t / ("seq" + std::to_string(i % 2) + "/f" + std::to_string(i / 2) + "/rgb.png");
    fs::create_directories(fs::path(p).parent_path());
    cv::imwrite(p, frames[static_cast<std::size_t>(i)]);
    list << fs::relative(p, t.path()).string() << "\n";
  }
  list.close();
  SegmentJob job;
  job.input = t / "list.txt";
  job.outdir = t / "out";
  job.params = small_params();
  job.overlay = true;
  SegmentSummary s = run_segment(job);
  EXPECT_EQ(s.frames, 4u);
  std::ifstream in(t / "out/run.json");
  nlohmann::json j = nlohmann::json::parse(in);
  ASSERT_EQ(j["frames"].size(), 4u);
  std::set<std::string> names;
  for (const auto& f : j["frames"]) {
    const std::string lab = f["labels"];
    names.insert(lab);
    cv::Mat m = cv::imread((fs::path(t / "out") / lab).string(), cv::IMREAD_UNCHANGED);
    ASSERT_FALSE(m.empty()) << lab;
    EXPECT_EQ(m.depth(), CV_16U);
    EXPECT_EQ(m.cols, 160);
    EXPECT_EQ(m.rows, 120);
    EXPECT_TRUE(fs::exists(fs::path(t / "out") / f["overlay"].get<std::string>()));
  }
  EXPECT_EQ(names.size(), 4u);  // all four rgb.png got distinct names
  EXPECT_EQ(j["params"]["k_global"], 6);
  EXPECT_EQ(j["backbone"]["name"], "color");
  EXPECT_FALSE(fs::exists(t / "out/cache"));
  for (const auto& e : fs::recursive_directory_iterator(t / "out"))
    EXPECT_EQ(e.path().string().find(".tmp."), std::string::npos) << "leftover temp file " << e.path();
}

TEST(RunSegment, VideoInput) {
  fst::TempDir t;
  std::vector<cv::Mat> frames = demo_frames(t, 6);
  cv::VideoWriter vw(t / "v.avi", cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 15, frames[0].size());
  ASSERT_TRUE(vw.isOpened());
  for (const auto& f : frames) vw.write(f);
  vw.release();
  SegmentJob job;
  job.input = t / "v.avi";
  job.outdir = t / "out";
  job.params = small_params();
  job.stride = 2;
  SegmentSummary s = run_segment(job);
  EXPECT_EQ(s.frames, 3u);
  cv::Mat m = read_label_png(t / "out/labels/v_000004.png");
  EXPECT_EQ(m.size(), frames[0].size());
}

TEST(RunSegment, SkipBadRecordsTheFrame) {
  fst::TempDir t;
  std::vector<cv::Mat> frames = demo_frames(t, 3);
  fs::create_directories(t / "in");
  cv::imwrite(t / "in/1.png", frames[0]);
  std::ofstream(t / "in/2.png") << "garbage";
  cv::imwrite(t / "in/3.png", frames[1]);
  SegmentJob job;
  job.input = t / "in";
  job.outdir = t / "out";
  job.params = small_params();
  EXPECT_THROW(run_segment(job), Error);
  EXPECT_FALSE(fs::exists(t / "out/run.json"));
  job.skip_bad = true;
  SegmentSummary s = run_segment(job);
  EXPECT_EQ(s.frames, 2u);
  ASSERT_EQ(s.skipped.size(), 1u);
  EXPECT_NE(s.skipped[0].find("2.png"), std::string::npos);
}

TEST(Segmenter, FramesComputedElsewhereGiveTheSameLabels) {
  // The distributed map's hand-over without MPI: frames 5-7 (the end of window 1) computed by a
  // second segmenter sharing the cache, serialised, and added to the first.
  fst::TempDir t;
  const std::vector<cv::Mat> frames = demo_frames(t, 10);
  const PipelineParams p = small_params();
  const std::vector<LabelMap> ref = segment(frames, p, t / "ref");
  auto bb = make_backbone(BackboneOptions{});
  Segmenter owner(p, *bb, t / "cache"), helper(p, *bb, t / "cache");
  std::vector<std::string> handed;
  for (std::size_t i = 5; i < 8; ++i) handed.push_back(helper.compute_frame(view_of(frames[i], PixelFormat::BGR8), i, "", ""));
  EXPECT_EQ(helper.frames(), 0u) << "compute_frame adds nothing";
  for (std::size_t i = 0; i < 5; ++i) owner.add_frame(view_of(frames[i], PixelFormat::BGR8));
  EXPECT_THROW(owner.add_computed_frame(handed[1], "6.bin"), Error) << "frame 6 where 5 is due";
  for (const std::string& b : handed) owner.add_computed_frame(b, "frame.bin");
  for (std::size_t i = 8; i < 10; ++i) owner.add_frame(view_of(frames[i], PixelFormat::BGR8));
  owner.finish();
  ASSERT_EQ(owner.frames(), 10u);
  for (std::size_t i = 0; i < 10; ++i) EXPECT_EQ(owner.labels(i).labels, ref[i].labels) << "frame " << i;
  EXPECT_THROW(owner.add_computed_frame(handed[0].substr(0, 20), "5.bin"), Error);
}

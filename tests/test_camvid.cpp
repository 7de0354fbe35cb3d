// The paper's effect on real data: the temporal pipeline's labels stay consistent over a CamVid
// sequence, so one sequence-wide mapping scores far higher than for per-frame clustering.
#include <gtest/gtest.h>

#include <fstream>

#include "frontier_seg/segmenter.hpp"
#include "metrics/eval_job.hpp"
#include "test_util.hpp"

using namespace frontier_seg;
namespace fs = std::filesystem;

TEST(CamVid, TemporalBeatsPerFrameInTemporalMode) {
  FS_REQUIRE_SHARED("data/camvid/CamVid/val");
  std::vector<std::string> files;
  for (const auto& e : fs::directory_iterator(shared_path))
    if (e.path().filename().string().rfind("0016E5_", 0) == 0) files.push_back(e.path().string());
  std::sort(files.begin(), files.end());
  ASSERT_GE(files.size(), 20u);
  fst::TempDir t;
  {
    std::ofstream list(t / "list.txt");
    for (std::size_t i = 0; i < 20; ++i) list << files[i] << "\n";
  }
  double miou[2];
  for (int per_frame = 0; per_frame < 2; ++per_frame) {
    SegmentJob job;
    job.input = t / "list.txt";
    job.outdir = t / (per_frame ? "pf" : "tmp");
    job.params.per_frame = per_frame != 0;
    job.params.threads = 2;
    run_segment(job);
    EvalJob ej;
    ej.pred_dir = job.outdir;
    ej.format = GtFormat::CamVid;
    EvalResult r = run_eval(ej);
    EXPECT_EQ(r.frames, 20u);
    miou[per_frame] = r.temporal.mIoU;
    std::printf("[camvid 0016E5 x20] %s: temporal-mode mIoU %.2f, zero-shot mIoU %.2f\n",
                per_frame ? "per-frame" : "temporal", r.temporal.mIoU, r.zeroshot.mIoU);
  }
  EXPECT_GT(miou[0], 2.0 * miou[1]);
  EXPECT_GT(miou[0], 25.0);
}

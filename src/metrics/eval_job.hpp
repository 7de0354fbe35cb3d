#pragma once
// The `eval` job: pairs a segment output folder with ground truth, scores it and writes
// metrics.json, confusion.csv and confusion.png.
#include <string>
#include <array>
#include <memory>
#include <vector>

#include "frontier_seg/metrics.hpp"
#include "metrics/ground_truth.hpp"

namespace frontier_seg {

struct EvalJob {
  std::string pred_dir;     ///< output folder of `segment` (holds run.json)
  std::string gt_dir;       ///< optional: annotations matched by file stem
  GtFormat format = GtFormat::Auto;  ///< Auto: recognised from the frame paths
  std::string colormap;
  int void_id = -1;
  bool temporal = true, zeroshot = true;
  Matching matching = Matching::Majority;
  std::string out_json;     ///< "" = OUTDIR/metrics.json
  bool allow_missing = false;
  bool report = false;      ///< also write report.html beside the JSON
};

struct EvalResult {
  std::size_t frames = 0;
  std::vector<std::string> missing;  ///< inputs without ground truth (allow_missing)
  std::vector<std::string> class_names;
  MetricsBlock temporal, zeroshot;
  std::vector<int> temporal_mapping;
  std::vector<std::array<int, 3>> class_rgb;
  std::string json_path;
  std::string report_path;  ///< "" unless EvalJob::report
};

EvalResult run_eval(const EvalJob& job);
/// Re-runs the evaluation recorded in OUTDIR/metrics.json with a report (`frontier-seg report`).
EvalResult run_report(const std::string& outdir);
/// mmsegmentation-style per-class table (markdown) for one block.
std::string markdown_table(const MetricsBlock& b, const std::string& title);

}  // namespace frontier_seg

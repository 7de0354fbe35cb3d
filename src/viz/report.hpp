#pragma once
// The static HTML report a user opens to see whether a run worked: a strip of sampled frames
// (image | ground truth | prediction | overlay), the metrics tables and the confusion image.
#include <string>
#include <vector>

#include "metrics/eval_job.hpp"
#include "metrics/ground_truth.hpp"

namespace frontier_seg {

struct ReportFrame {
  std::string input;     ///< frame path as in run.json
  std::string labels;    ///< label PNG
  std::string gt;        ///< annotation file
};

/// Writes OUTDIR/report.html and OUTDIR/report/*.jpg (atomically). `frames` are the evaluated
/// frames in order; up to `samples` are shown, evenly spread.
std::string write_report(const std::string& outdir, const EvalResult& result, const GroundTruth& gt,
                         const std::vector<ReportFrame>& frames, int samples = 8);

}  // namespace frontier_seg

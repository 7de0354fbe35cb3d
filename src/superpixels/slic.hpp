#pragma once
// Paper step 1: CIELAB, Gaussian blur, SLICO superpixels with connectivity enforced.
#include <opencv2/core.hpp>

#include "frontier_seg/params.hpp"

namespace frontier_seg {

struct Superpixels {
  cv::Mat labels;  ///< CV_32S, same size as the input, ids in [0, count)
  int count = 0;
};

/// `bgr`: CV_8UC3 frame already at working size.
Superpixels compute_superpixels(const cv::Mat& bgr, const SuperpixelParams& params);

/// Fills OpenCV's BGR->Lab lookup tables (once per process; later callers wait for the first).
/// OpenCV 4.6 fills them on first use without a lock — two threads converting at once for the
/// first time race on them (LeakSanitizer saw the loser's tables leak) — and computes them in software floating point: ~110-160 ms here, so
/// the run starts it beside loading the backbone's weights.
void prepare_lab_tables();

/// Renumbers labels to 0..n-1 in order of first appearance (row-major); returns n.
int compact_labels(cv::Mat& labels);

}  // namespace frontier_seg

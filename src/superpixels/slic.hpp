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

/// Renumbers labels to 0..n-1 in order of first appearance (row-major); returns n.
int compact_labels(cv::Mat& labels);

}  // namespace frontier_seg

#pragma once
// Our own SLICO (zero-parameter SLIC, Achanta et al. 2012) for the speed target: the same
// algorithm as OpenCV ximgproc's SLICO (grid seeds moved to the lowest gradient, 2S x 2S search,
// per-cluster adaptive colour normaliser, connectivity enforcement), on 8-bit Lab with integer
// colour distances and a row-parallel assignment.
#include <opencv2/core.hpp>

namespace frontier_seg {

/// `lab`: CV_8UC3 CIELAB (already blurred). Returns CV_32S labels 0..n-1 (compacted), sets n.
cv::Mat fast_slico(const cv::Mat& lab, int region_size, int iterations, int min_element_percent, int& n);

}  // namespace frontier_seg

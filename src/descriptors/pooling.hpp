#pragma once
// Paper step 3: exact masked average pooling of a bilinearly upsampled feature map, computed as
// (sparse segment-to-grid weights) x (grid features). The H x W x D upsampled tensor is never formed.
#include <cstdint>
#include <vector>

namespace frontier_seg {

/// CSR matrix of n_segments rows over h*w grid cells: row s holds, for every cell, the average over
/// the pixels of segment s of that cell's bilinear interpolation weight. Each row sums to 1.
struct SegmentWeights {
  int n_segments = 0;
  int n_cells = 0;
  std::vector<int> row_ptr;            ///< n_segments + 1
  std::vector<int> cell;               ///< nnz cell indices (gy * w + gx), ascending within a row
  std::vector<float> weight;           ///< nnz weights
  std::vector<std::uint32_t> pixels;   ///< pixels per segment
};

/// Bilinear sample position of pixel centres on a grid, PyTorch `interpolate(mode="bilinear",
/// align_corners=False)` semantics: for pixel x the source coordinate is (x+0.5)*w/extent - 0.5,
/// clamped to [0, w-1]. Pixels beyond `extent` clamp onto the last cell.
struct AxisWeights {
  std::vector<int> i0, i1;
  std::vector<float> a1;  ///< weight of i1; i0 gets 1 - a1
};
AxisWeights bilinear_axis(int pixels, int cells, int extent);

/// labels: H x W row-major ids in [0, n). Grid h x w covers the top-left extent_w x extent_h pixels.
SegmentWeights segment_grid_weights(int H, int W, const std::int32_t* labels, int n, int h, int w,
                                    int extent_w, int extent_h);

/// out (n_segments x D) = weights x features (h*w x D).
void pool_features(const SegmentWeights& weights, int D, const float* features, float* out);

/// Naive reference: forms each pixel's interpolated feature and averages per segment. O(H*W*D);
/// for tests and benchmarks only.
void pool_features_naive(int H, int W, const std::int32_t* labels, int n, int h, int w, int extent_w,
                         int extent_h, int D, const float* features, float* out);

}  // namespace frontier_seg

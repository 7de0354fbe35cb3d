#pragma once
// Our own SLICO (zero-parameter SLIC, Achanta et al. 2012) for the speed target: the same
// algorithm as OpenCV ximgproc's SLICO (grid seeds moved to the lowest gradient, 2S x 2S search,
// per-cluster adaptive colour normaliser, connectivity enforcement), on 8-bit Lab with integer
// colour distances and a row-parallel assignment.
#include <cstdint>

#include <opencv2/core.hpp>

namespace frontier_seg {

struct SlicCentre {
  float l, a, b, x, y;
};

/// Bytes the L, A, B planes given to assign_band() must stay readable past their last pixel.
constexpr int kSlicPad = 16;
enum class SlicKernel { best, plain, avx2, avx512 };

/// The assignment step on rows [ya, yb) of a W-wide 8-bit L, A, B image: each of the K centres
/// scans its (2S+1)-square window, and a pixel whose SLICO distance
/// |lab - c|^2 * inv_ml[k] + |xy - c|^2 * inv_s2 is below dist[] takes k in label[] and that
/// distance in dist[], its colour part in dlab[]. Every kernel gives the same floats; `best` picks
/// the widest the CPU has (a test runs the others).
void assign_band(const std::uint8_t* L, const std::uint8_t* A, const std::uint8_t* B, int W, int ya, int yb, int S, const SlicCentre* c, int K,
                 const float* inv_ml, float inv_s2, float* dist, std::int32_t* label, float* dlab, SlicKernel kernel = SlicKernel::best);

/// `lab`: CV_8UC3 CIELAB (already blurred). Returns CV_32S labels 0..n-1 (compacted), sets n.
cv::Mat fast_slico(const cv::Mat& lab, int region_size, int iterations, int min_element_percent, int& n);

}  // namespace frontier_seg

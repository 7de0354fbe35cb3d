#pragma once
// 16-bit label PNGs (outputs) and raw superpixel maps (cache).
#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace frontier_seg {

/// Writes a CV_16U label image as PNG atomically.
void write_label_png(const std::string& path, const cv::Mat& labels16);
/// Reads a label PNG (8- or 16-bit, one channel) into CV_16U; throws Error(Input).
cv::Mat read_label_png(const std::string& path);

}  // namespace frontier_seg

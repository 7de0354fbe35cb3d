#pragma once
/// @file opencv.hpp
/// Optional OpenCV convenience: header-only conversions between cv::Mat and the plain buffers of
/// the public API. Include it only where OpenCV is already in your interface.
#include <opencv2/core.hpp>

#include "frontier_seg/image.hpp"

namespace frontier_seg {

/// Non-owning view of an 8-bit BGR (OpenCV's default), or one-channel grey, Mat.
inline ImageView view_bgr(const cv::Mat& m) {
  ImageView v;
  v.width = m.cols;
  v.height = m.rows;
  v.stride = m.step[0];
  v.format = m.channels() == 1 ? PixelFormat::GRAY8 : PixelFormat::BGR8;
  v.data = m.data;
  return v;
}

/// A CV_16UC1 Mat sharing the label buffer (valid while `labels` lives and is not resized).
inline cv::Mat as_mat(LabelMap& labels) {
  return cv::Mat(labels.height, labels.width, CV_16UC1, labels.labels.data());
}

}  // namespace frontier_seg

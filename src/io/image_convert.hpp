#pragma once
// The boundary between public ImageView buffers and cv::Mat.
#include <opencv2/core.hpp>

#include "frontier_seg/image.hpp"

namespace frontier_seg {

/// Copies a view into a BGR8 Mat (what OpenCV stages expect). Throws Error(InvalidArgument) for an
/// empty or inconsistent view.
cv::Mat to_bgr_mat(const ImageView& view);
/// Non-owning view of a CV_8UC3 Mat in `format` channel order (RGB8 or BGR8 as the Mat holds).
ImageView view_of(const cv::Mat& mat, PixelFormat format);
/// Resizes to size x size (area filter when shrinking, bilinear when enlarging).
cv::Mat resize_square(const cv::Mat& bgr, int size);

}  // namespace frontier_seg

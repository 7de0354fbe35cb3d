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
/// Fills OpenCV's BGR->Lab lookup tables once per process; a caller that comes while another
/// thread fills them waits. Call it before any cvtColor to or from Lab: OpenCV 4.6 fills them on
/// first use without a lock, so two threads converting at once for the first time race on them
/// (LeakSanitizer saw the loser's tables leak), and it computes them in software floating point
/// (~0.13 s here), so a run starts it on a second thread while the backbone's weights load.
void prepare_lab_tables();
/// Resizes to size x size (area filter when shrinking, bilinear when enlarging).
cv::Mat resize_square(const cv::Mat& bgr, int size);

}  // namespace frontier_seg

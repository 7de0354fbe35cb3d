#include "io/image_convert.hpp"

#include <mutex>
#include <opencv2/imgproc.hpp>

#include "frontier_seg/error.hpp"

namespace frontier_seg {

cv::Mat to_bgr_mat(const ImageView& v) {
  if (v.width <= 0 || v.height <= 0 || v.data == nullptr)
    throw Error(ErrorKind::InvalidArgument, "", "empty image");
  if (v.stride < static_cast<std::size_t>(v.width * v.channels()))
    throw Error(ErrorKind::InvalidArgument, "", "image stride smaller than width * channels");
  cv::Mat src(v.height, v.width, v.channels() == 1 ? CV_8UC1 : CV_8UC3, const_cast<std::uint8_t*>(v.data), v.stride);
  cv::Mat out;
  switch (v.format) {
    case PixelFormat::BGR8: out = src.clone(); break;
    case PixelFormat::RGB8: cv::cvtColor(src, out, cv::COLOR_RGB2BGR); break;
    case PixelFormat::GRAY8: cv::cvtColor(src, out, cv::COLOR_GRAY2BGR); break;
  }
  return out;
}

ImageView view_of(const cv::Mat& mat, PixelFormat format) {
  CV_Assert(mat.type() == CV_8UC3 || (mat.type() == CV_8UC1 && format == PixelFormat::GRAY8));
  ImageView v;
  v.width = mat.cols;
  v.height = mat.rows;
  v.stride = mat.step[0];
  v.format = format;
  v.data = mat.data;
  return v;
}

void prepare_lab_tables() {
  static std::once_flag once;
  std::call_once(once, [] {
    cv::Mat px(1, 1, CV_8UC3, cv::Scalar(0, 0, 0)), lab;
    cv::cvtColor(px, lab, cv::COLOR_BGR2Lab);
  });
}

cv::Mat resize_square(const cv::Mat& bgr, int size) {
  if (bgr.cols == size && bgr.rows == size) return bgr;
  cv::Mat out;
  const bool shrink = bgr.cols * bgr.rows > size * size;
  cv::resize(bgr, out, cv::Size(size, size), 0, 0, shrink ? cv::INTER_AREA : cv::INTER_LINEAR);
  return out;
}

}  // namespace frontier_seg

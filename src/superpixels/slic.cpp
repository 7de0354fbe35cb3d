#include "superpixels/slic.hpp"

#include "io/opencv_module.hpp"
#include "superpixels/fast_slico.hpp"
#include "superpixels/lab8.hpp"

#include <opencv2/imgproc.hpp>
#include <vector>

namespace frontier_seg {

int compact_labels(cv::Mat& labels) {
  CV_Assert(labels.type() == CV_32S);
  double mx = 0;
  cv::minMaxLoc(labels, nullptr, &mx);
  std::vector<int> remap(static_cast<std::size_t>(mx) + 1, -1);
  int n = 0;
  for (int y = 0; y < labels.rows; ++y) {
    int* row = labels.ptr<int>(y);
    for (int x = 0; x < labels.cols; ++x) {
      int& r = remap[static_cast<std::size_t>(row[x])];
      if (r < 0) r = n++;
      row[x] = r;
    }
  }
  return n;
}

Superpixels compute_superpixels(const cv::Mat& bgr, const SuperpixelParams& params) {
  CV_Assert(bgr.type() == CV_8UC3);
  cv::Mat lab(bgr.size(), CV_8UC3);
  if (bgr.isContinuous()) bgr8_to_lab8(bgr.total(), bgr.ptr<std::uint8_t>(), lab.ptr<std::uint8_t>());
  else
    for (int y = 0; y < bgr.rows; ++y) bgr8_to_lab8(static_cast<std::size_t>(bgr.cols), bgr.ptr<std::uint8_t>(y), lab.ptr<std::uint8_t>(y));
  if (params.blur_sigma > 0) cv::GaussianBlur(lab, lab, cv::Size(0, 0), params.blur_sigma);
  Superpixels sp;
  if (params.fast_slico) {
    sp.labels = fast_slico(lab, params.region_size, params.iterations, params.min_element_percent, sp.count);
    return sp;
  }
  opencv_module("OpenCV's SLICO (fast_slico off)")
      .slico(lab, params.region_size, params.ruler, params.iterations, params.min_element_percent, sp.labels);
  sp.count = compact_labels(sp.labels);
  return sp;
}

}  // namespace frontier_seg

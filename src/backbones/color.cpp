#include "backbones/color.hpp"

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "frontier_seg/error.hpp"
#include "io/image_convert.hpp"

namespace frontier_seg {

std::string ColorBackbone::describe() const {
  return "color: stride-8 grid of Lab mean/std, gradient energy, 6-bin orientation histogram, texture energy (D=14, no weights)";
}

FeatureMap ColorBackbone::extract(const ImageView& view) {
  if (view.width < min_input_size() || view.height < min_input_size())
    throw Error(ErrorKind::InvalidArgument, "", "color backbone needs images of at least 16x16 pixels");
  cv::Mat bgr = to_bgr_mat(view);
  cv::Mat f32, lab;
  bgr.convertTo(f32, CV_32FC3, 1.0 / 255.0);
  prepare_lab_tables();
  cv::cvtColor(f32, lab, cv::COLOR_BGR2Lab);
  std::vector<cv::Mat> ch(3);
  cv::split(lab, ch);
  // Scales that bring L (0..100) and a, b (about -100..100) to comparable unit ranges.
  ch[0] *= 1.0 / 100.0;
  ch[1] *= 1.0 / 60.0;
  ch[2] *= 1.0 / 60.0;
  cv::Mat dx, dy, mag, ang;
  cv::Sobel(ch[0], dx, CV_32F, 1, 0, 3, 0.25);
  cv::Sobel(ch[0], dy, CV_32F, 0, 1, 3, 0.25);
  cv::cartToPolar(dx, dy, mag, ang);
  cv::Mat blurred, tex;
  cv::GaussianBlur(ch[0], blurred, cv::Size(0, 0), 2.0);
  cv::absdiff(ch[0], blurred, tex);

  const int bins = 6;
  std::vector<cv::Mat> planes;
  for (int c = 0; c < 3; ++c) planes.push_back(ch[static_cast<std::size_t>(c)]);
  for (int c = 0; c < 3; ++c) planes.push_back(ch[static_cast<std::size_t>(c)].mul(ch[static_cast<std::size_t>(c)]));
  planes.push_back(mag);
  for (int b = 0; b < bins; ++b) planes.push_back(cv::Mat::zeros(mag.size(), CV_32F));
  for (int y = 0; y < mag.rows; ++y) {
    const float* m = mag.ptr<float>(y);
    const float* a = ang.ptr<float>(y);
    for (int x = 0; x < mag.cols; ++x) {
      float t = a[x];
      if (t >= static_cast<float>(CV_PI)) t -= static_cast<float>(CV_PI);  // unsigned orientation
      int b = static_cast<int>(t / static_cast<float>(CV_PI) * bins);
      if (b >= bins) b = bins - 1;
      if (b < 0) b = 0;
      planes[static_cast<std::size_t>(7 + b)].ptr<float>(y)[x] = m[x];
    }
  }
  planes.push_back(tex);
  for (auto& p : planes) cv::boxFilter(p, p, CV_32F, cv::Size(2 * kStride, 2 * kStride), cv::Point(-1, -1), true, cv::BORDER_REFLECT);

  FeatureMap fm;
  fm.h = view.height / kStride;
  fm.w = view.width / kStride;
  fm.dim = kDim;
  fm.extent_h = fm.h * kStride;
  fm.extent_w = fm.w * kStride;
  fm.data.resize(static_cast<std::size_t>(fm.h) * fm.w * kDim);
  for (int gy = 0; gy < fm.h; ++gy) {
    const int y = gy * kStride + kStride / 2;
    for (int gx = 0; gx < fm.w; ++gx) {
      const int x = gx * kStride + kStride / 2;
      float* o = fm.data.data() + (static_cast<std::size_t>(gy) * fm.w + gx) * kDim;
      float mean[3], var[3];
      for (int c = 0; c < 3; ++c) {
        mean[c] = planes[static_cast<std::size_t>(c)].at<float>(y, x);
        var[c] = std::max(0.0f, planes[static_cast<std::size_t>(3 + c)].at<float>(y, x) - mean[c] * mean[c]);
        o[c] = mean[c];
        o[3 + c] = 2.0f * std::sqrt(var[c]);
      }
      const float g = planes[6].at<float>(y, x);
      o[6] = 4.0f * g;
      for (int b = 0; b < bins; ++b) o[7 + b] = g > 1e-6f ? 0.5f * planes[static_cast<std::size_t>(7 + b)].at<float>(y, x) / g : 0.0f;
      o[13] = 8.0f * planes[13].at<float>(y, x);
    }
  }
  return fm;
}

}  // namespace frontier_seg

#include <algorithm>

#include "frontier_seg/error.hpp"
#include "frontier_seg/viz.hpp"
#include "io/image_convert.hpp"
#include "viz/palette.hpp"

namespace frontier_seg {

void cluster_rgb(int id, std::uint8_t rgb[3]) {
  const cv::Vec3b c = palette_color(id);
  rgb[0] = c[2];
  rgb[1] = c[1];
  rgb[2] = c[0];
}

std::vector<std::uint8_t> colorize_rgb(const LabelMap& labels) {
  std::vector<std::uint8_t> out(labels.labels.size() * 3);
  for (std::size_t i = 0; i < labels.labels.size(); ++i) cluster_rgb(labels.labels[i], &out[3 * i]);
  return out;
}

std::vector<std::uint8_t> overlay_rgb(const ImageView& image, const LabelMap& labels, float alpha) {
  if (image.width != labels.width || image.height != labels.height)
    throw Error(ErrorKind::InvalidArgument, "", "overlay: image and labels differ in size");
  cv::Mat bgr = to_bgr_mat(image);
  cv::Mat lab(labels.height, labels.width, CV_16U, const_cast<std::uint16_t*>(labels.labels.data()));
  cv::Mat ov = overlay(bgr, lab, alpha);
  std::vector<std::uint8_t> out(static_cast<std::size_t>(labels.width) * labels.height * 3);
  for (int y = 0; y < ov.rows; ++y)
    for (int x = 0; x < ov.cols; ++x) {
      const cv::Vec3b p = ov.at<cv::Vec3b>(y, x);
      std::uint8_t* o = &out[(static_cast<std::size_t>(y) * ov.cols + x) * 3];
      o[0] = p[2];
      o[1] = p[1];
      o[2] = p[0];
    }
  return out;
}

std::vector<std::uint16_t> cluster_ids(const LabelMap& labels) {
  std::vector<char> seen(65536, 0);
  for (auto l : labels.labels) seen[l] = 1;
  std::vector<std::uint16_t> out;
  for (std::size_t i = 0; i < seen.size(); ++i)
    if (seen[i]) out.push_back(static_cast<std::uint16_t>(i));
  return out;
}

}  // namespace frontier_seg

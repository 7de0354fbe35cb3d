#include "viz/palette.hpp"

#include <cmath>

namespace frontier_seg {

namespace {
// The first colours are well separated by hand (Kelly-like); later ids walk the hue circle by
// the golden angle with varying value so neighbours stay distinguishable.
const unsigned char kBase[][3] = {
    {230, 25, 75},  {60, 180, 75},   {255, 225, 25}, {0, 130, 200},   {245, 130, 48},  {145, 30, 180},
    {70, 240, 240}, {240, 50, 230},  {210, 245, 60}, {250, 190, 212}, {0, 128, 128},   {220, 190, 255},
    {170, 110, 40}, {255, 250, 200}, {128, 0, 0},    {170, 255, 195}, {128, 128, 0},   {255, 215, 180},
    {0, 0, 128},    {128, 128, 128}, {255, 255, 255}, {90, 60, 20},   {40, 90, 40},    {120, 160, 220}};
constexpr int kNumBase = sizeof(kBase) / sizeof(kBase[0]);
}  // namespace

cv::Vec3b palette_color(int id) {
  if (id >= 0 && id < kNumBase) return cv::Vec3b(kBase[id][2], kBase[id][1], kBase[id][0]);
  const double h = std::fmod(id * 137.50776, 360.0) / 60.0;
  const double s = 0.65 + 0.35 * ((id * 7) % 3) / 2.0;
  const double v = 0.55 + 0.45 * ((id * 5) % 4) / 3.0;
  const double c = v * s, x = c * (1 - std::fabs(std::fmod(h, 2.0) - 1)), m = v - c;
  double r = 0, g = 0, b = 0;
  switch (static_cast<int>(h) % 6) {
    case 0: r = c; g = x; break;
    case 1: r = x; g = c; break;
    case 2: g = c; b = x; break;
    case 3: g = x; b = c; break;
    case 4: r = x; b = c; break;
    default: r = c; b = x; break;
  }
  auto u = [m](double t) { return static_cast<unsigned char>(std::lround((t + m) * 255)); };
  return cv::Vec3b(u(b), u(g), u(r));
}

cv::Mat colorize(const cv::Mat& labels16) {
  CV_Assert(labels16.type() == CV_16U);
  cv::Mat out(labels16.size(), CV_8UC3);
  for (int y = 0; y < labels16.rows; ++y) {
    const std::uint16_t* l = labels16.ptr<std::uint16_t>(y);
    cv::Vec3b* o = out.ptr<cv::Vec3b>(y);
    for (int x = 0; x < labels16.cols; ++x) o[x] = palette_color(l[x]);
  }
  return out;
}

cv::Mat overlay(const cv::Mat& bgr, const cv::Mat& labels16, float alpha) {
  CV_Assert(bgr.size() == labels16.size());
  cv::Mat col = colorize(labels16), out;
  cv::addWeighted(bgr, 1.0 - alpha, col, alpha, 0.0, out);
  for (int y = 0; y < labels16.rows; ++y) {
    const std::uint16_t* l = labels16.ptr<std::uint16_t>(y);
    const std::uint16_t* below = labels16.ptr<std::uint16_t>(std::min(y + 1, labels16.rows - 1));
    cv::Vec3b* o = out.ptr<cv::Vec3b>(y);
    for (int x = 0; x < labels16.cols; ++x) {
      const int xr = std::min(x + 1, labels16.cols - 1);
      if (l[x] != l[xr] || l[x] != below[x]) o[x] = cv::Vec3b(0, 0, 0);
    }
  }
  return out;
}

}  // namespace frontier_seg

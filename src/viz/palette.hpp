#pragma once
// Fixed colours per cluster id, so the same id has the same colour in every frame and every run.
#include <cstdint>

#include <opencv2/core.hpp>

namespace frontier_seg {

/// BGR colour of cluster `id`.
cv::Vec3b palette_color(int id);
/// CV_16U labels -> CV_8UC3 colours.
cv::Mat colorize(const cv::Mat& labels16);
/// 50/50 blend of a BGR image and its colourised labels (same size), with cluster borders darkened.
cv::Mat overlay(const cv::Mat& bgr, const cv::Mat& labels16, float alpha = 0.5f);

}  // namespace frontier_seg

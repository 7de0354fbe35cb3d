#pragma once
// OpenCV's imgcodecs, videoio and ximgproc behind a table of functions in a module of their own
// (libfrontier_seg_opencv.so, opencv_module_impl.cpp; modules.hpp: why), loaded the first time
// something needs one of them: an image format other than plain PNG / JPEG (image_codec.hpp), an
// .mp4 overlay video, a V4L2 camera, OpenCV's own SLICO. Debian's builds of the three pull in
// ~240 shared libraries (GDAL, gdcm, GStreamer, ...).
#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace frontier_seg {

struct OpenCvModule {
  int abi;  ///< kOpenCvModuleAbi of the module's build
  cv::Mat (*imread)(const std::string& path, int flags);
  cv::Mat (*imdecode)(const std::uint8_t* data, std::size_t size, int flags);
  bool (*imencode)(const std::string& ext, const cv::Mat& image, std::vector<std::uint8_t>& out, const std::vector<int>& params);
  /// An MPEG-4 Part 2 ('mp4v') writer through FFmpeg; null when it cannot open.
  void* (*writer_open)(const std::string& path, double fps, int width, int height);
  void (*writer_write)(void* writer, const cv::Mat& frame);
  void (*writer_close)(void* writer);
  /// A V4L2 device; null when it cannot open.
  void* (*camera_open)(const std::string& device);
  bool (*camera_grab)(void* camera);
  bool (*camera_read)(void* camera, cv::Mat& frame);
  double (*camera_get)(void* camera, int prop);
  void (*camera_close)(void* camera);
  /// ximgproc's SLICO on a Lab image: iterate, enforce connectivity (percent > 0), its labels.
  void (*slico)(const cv::Mat& lab, int region_size, float ruler, int iterations, int min_element_percent, cv::Mat& labels);
};
constexpr int kOpenCvModuleAbi = 1;

/// The module (module_symbol()); throws Error(Input) naming it and `needed_for` when it cannot be loaded.
const OpenCvModule& opencv_module(const std::string& needed_for);

}  // namespace frontier_seg

// The optional OpenCV module (opencv_module.hpp): the only code that links OpenCV's imgcodecs,
// videoio and ximgproc.
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <opencv2/ximgproc/slic.hpp>

#include "io/opencv_module.hpp"

namespace frontier_seg {
namespace {

cv::Mat imread(const std::string& path, int flags) {
  try {
    return cv::imread(path, flags);
  } catch (const cv::Exception&) {
    return {};
  }
}
cv::Mat imdecode(const std::uint8_t* data, std::size_t size, int flags) {
  try {
    return cv::imdecode(cv::Mat(1, static_cast<int>(size), CV_8U, const_cast<std::uint8_t*>(data)), flags);
  } catch (const cv::Exception&) {
    return {};  // as imread: an image that does not decode is an empty one
  }
}
bool imencode(const std::string& ext, const cv::Mat& image, std::vector<std::uint8_t>& out, const std::vector<int>& params) {
  return cv::imencode(ext, image, out, params);
}
void* writer_open(const std::string& path, double fps, int width, int height) {
  auto* w = new cv::VideoWriter(path, cv::CAP_FFMPEG, cv::VideoWriter::fourcc('m', 'p', '4', 'v'), fps, cv::Size(width, height));
  if (w->isOpened()) return w;
  delete w;
  return nullptr;
}
void writer_write(void* w, const cv::Mat& frame) { static_cast<cv::VideoWriter*>(w)->write(frame); }
void writer_close(void* w) { delete static_cast<cv::VideoWriter*>(w); }
void* camera_open(const std::string& device) {
  auto* c = new cv::VideoCapture(device, cv::CAP_V4L2);
  if (c->isOpened()) return c;
  delete c;
  return nullptr;
}
bool camera_grab(void* c) { return static_cast<cv::VideoCapture*>(c)->grab(); }
bool camera_read(void* c, cv::Mat& frame) { return static_cast<cv::VideoCapture*>(c)->read(frame); }
double camera_get(void* c, int prop) { return static_cast<cv::VideoCapture*>(c)->get(prop); }
void camera_close(void* c) { delete static_cast<cv::VideoCapture*>(c); }
void slico(const cv::Mat& lab, int region_size, float ruler, int iterations, int min_element_percent, cv::Mat& labels) {
  cv::Ptr<cv::ximgproc::SuperpixelSLIC> slic = cv::ximgproc::createSuperpixelSLIC(lab, cv::ximgproc::SLICO, region_size, ruler);
  slic->iterate(iterations);
  if (min_element_percent > 0) slic->enforceLabelConnectivity(min_element_percent);
  slic->getLabels(labels);
}

const OpenCvModule kModule{kOpenCvModuleAbi, imread, imdecode,     imencode,   writer_open, writer_write, writer_close,
                           camera_open,      camera_grab,  camera_read, camera_get, camera_close, slico};

}  // namespace
}  // namespace frontier_seg

extern "C" __attribute__((visibility("default"))) const frontier_seg::OpenCvModule* frontier_seg_opencv_module() {
  return &frontier_seg::kModule;
}

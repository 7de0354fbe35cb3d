#include "io/label_io.hpp"

#include <opencv2/imgcodecs.hpp>  // the IMWRITE_ constants only

#include "frontier_seg/error.hpp"
#include "io/atomic_file.hpp"
#include "io/image_codec.hpp"

namespace frontier_seg {

void write_label_png(const std::string& path, const cv::Mat& labels16) {
  CV_Assert(labels16.type() == CV_16UC1);
  // Label maps are runs of equal values: zlib's RLE strategy is both faster and smaller than its
  // default here (480x360 CamVid labels: 2.2 ms / 9.9 KB vs 3.2 ms / 14 KB at level 1).
  write_image_atomic(path, labels16, {cv::IMWRITE_PNG_COMPRESSION, 1, cv::IMWRITE_PNG_STRATEGY, cv::IMWRITE_PNG_STRATEGY_RLE});
}

cv::Mat read_label_png(const std::string& path) {
  cv::Mat m;
  try {
    m = read_image(path, ImageRead::unchanged);
  } catch (const cv::Exception&) {
    m.release();
  }
  if (m.empty()) throw Error(ErrorKind::Input, path, "cannot read label image");
  if (m.channels() != 1) throw Error(ErrorKind::Input, path, "label image must have one channel, got " + std::to_string(m.channels()));
  if (m.depth() == CV_8U) m.convertTo(m, CV_16U);
  if (m.depth() != CV_16U) throw Error(ErrorKind::Input, path, "label image must be 8- or 16-bit");
  return m;
}

}  // namespace frontier_seg

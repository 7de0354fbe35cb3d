#include "io/bag/label_bag.hpp"

#include <opencv2/imgcodecs.hpp>  // the IMWRITE_ constants only

#include "frontier_seg/error.hpp"
#include "io/bag/mcap.hpp"
#include "io/bag/ros_image.hpp"
#include "io/image_codec.hpp"

namespace frontier_seg::bag {

LabelBagWriter::LabelBagWriter(const std::string& path) : w_(std::make_unique<McapWriter>(path)) {
  const std::uint16_t img = w_->add_schema("sensor_msgs/msg/Image", ros2msg_image_schema());
  const std::uint16_t comp = w_->add_schema("sensor_msgs/msg/CompressedImage", ros2msg_compressed_schema());
  labels_ = w_->add_channel(img, "/frontier_seg/labels");
  overlay_ = w_->add_channel(comp, "/frontier_seg/overlay");
}

LabelBagWriter::~LabelBagWriter() = default;

void LabelBagWriter::add(std::int64_t stamp_ns, std::uint64_t log_time_ns, const std::string& frame_id, const cv::Mat& labels,
                         const cv::Mat& overlay) {
  CV_Assert(labels.type() == CV_16U);
  const cv::Mat l = labels.isContinuous() ? labels : labels.clone();
  // mono16 little-endian, as is_bigendian = 0 says (x86 and ARM are both little-endian hosts).
  const Bytes msg = encode_cdr_image(stamp_ns, frame_id, static_cast<std::uint32_t>(l.rows), static_cast<std::uint32_t>(l.cols), "mono16",
                                     static_cast<std::uint32_t>(l.cols * 2), l.data, l.total() * 2);
  const std::uint64_t pub = static_cast<std::uint64_t>(std::max<std::int64_t>(stamp_ns, 0));
  w_->write(labels_, log_time_ns, pub, msg);
  if (!overlay.empty()) {
    std::vector<std::uint8_t> jpg;
    if (!encode_image(".jpg", overlay, jpg, {cv::IMWRITE_JPEG_QUALITY, 90})) throw Error(ErrorKind::Output, "", "cannot encode an overlay as JPEG");
    w_->write(overlay_, log_time_ns, pub, encode_cdr_compressed(stamp_ns, frame_id, "jpeg", jpg.data(), jpg.size()));
  }
}

void LabelBagWriter::close() { w_->close(); }

}  // namespace frontier_seg::bag

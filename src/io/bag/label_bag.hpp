#pragma once
// --output-bag: the labels (/frontier_seg/labels, sensor_msgs/msg/Image mono16 cluster ids) and
// overlays (/frontier_seg/overlay, sensor_msgs/msg/CompressedImage jpeg) as an MCAP bag that
// Foxglove and rosbag2 play beside the camera.
#include <cstdint>
#include <memory>
#include <string>

#include <opencv2/core.hpp>

namespace frontier_seg::bag {

class McapWriter;

class LabelBagWriter {
 public:
  explicit LabelBagWriter(const std::string& path);
  ~LabelBagWriter();
  /// labels: CV_16U cluster ids; overlay: BGR8 (empty: no overlay message).
  void add(std::int64_t stamp_ns, std::uint64_t log_time_ns, const std::string& frame_id, const cv::Mat& labels, const cv::Mat& overlay);
  void close();

 private:
  std::unique_ptr<McapWriter> w_;
  std::uint16_t labels_ = 0, overlay_ = 0;
};

}  // namespace frontier_seg::bag

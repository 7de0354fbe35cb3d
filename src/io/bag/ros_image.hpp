#pragma once
// sensor_msgs/Image and sensor_msgs/CompressedImage: decoded from ROS 1 serialisation or ROS 2
// CDR, converted to BGR8, and encoded as CDR for the bags we write.
#include <cstdint>
#include <string>

#include <opencv2/core.hpp>

#include "io/bag/bytes.hpp"

namespace frontier_seg::bag {

enum class ImageKind { None, Raw, Compressed };
/// Raw for sensor_msgs/Image and sensor_msgs/msg/Image, Compressed for the CompressedImage types.
ImageKind image_kind(const std::string& type);

struct ImageMsg {
  ImageKind kind = ImageKind::None;
  std::int64_t stamp_ns = 0;  ///< header stamp (0 when the header has none)
  std::string frame_id;
  std::uint32_t height = 0, width = 0, step = 0;
  std::string encoding;  ///< Image: encoding; CompressedImage: format
  bool big_endian = false;
  const std::uint8_t* data = nullptr;  ///< points into the serialised message
  std::size_t size = 0;
};

/// Parses a serialised message. Truncated or malformed bytes throw Error(Input) naming `what`.
ImageMsg decode_ros1(ImageKind kind, const std::uint8_t* p, std::size_t n, const std::string& what);
ImageMsg decode_cdr(ImageKind kind, const std::uint8_t* p, std::size_t n, const std::string& what);

/// Encodings to_bgr() takes.
bool known_encoding(const std::string& encoding);
/// The image as BGR8 (mono16: the high byte). Checks step against width × pixel size and the
/// data length against step × height; throws Error(Input) naming `what`.
cv::Mat to_bgr(const ImageMsg& m, const std::string& what);
/// Width and height without decoding the pixels (compressed: from the image header).
cv::Size image_size(const ImageMsg& m);

/// ROS 2 CDR (little-endian) serialisations for the bags we write.
Bytes encode_cdr_image(std::int64_t stamp_ns, const std::string& frame_id, std::uint32_t height, std::uint32_t width,
                       const std::string& encoding, std::uint32_t step, const std::uint8_t* data, std::size_t size);
Bytes encode_cdr_compressed(std::int64_t stamp_ns, const std::string& frame_id, const std::string& format,
                            const std::uint8_t* data, std::size_t size);

/// ros2msg schema texts (with their dependencies) for the two types.
const std::string& ros2msg_image_schema();
const std::string& ros2msg_compressed_schema();

}  // namespace frontier_seg::bag

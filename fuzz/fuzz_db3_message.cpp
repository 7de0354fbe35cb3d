// A rosbag2 sqlite3 `messages.data` blob as the reader decodes it (type picked by the first byte).
#include "fuzz_bag_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  try {
    frontier_seg::bag::decode_db3_blob(data[0] & 1 ? "sensor_msgs/msg/CompressedImage" : "sensor_msgs/msg/Image", data + 1, size - 1);
  } catch (const frontier_seg::Error&) {
  }
  return 0;
}

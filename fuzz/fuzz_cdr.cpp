// ROS 2 CDR decoding of sensor_msgs Image and CompressedImage, then conversion to BGR.
#include "fuzz_bag_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace frontier_seg::bag;
  if (size < 1) return 0;
  const ImageKind k = data[0] & 1 ? ImageKind::Compressed : ImageKind::Raw;
  try {
    const ImageMsg m = decode_cdr(k, data + 1, size - 1, "fuzz");
    (void)to_bgr(m, "fuzz");
  } catch (const frontier_seg::Error&) {
  }
  try {
    const ImageMsg m = decode_ros1(k, data + 1, size - 1, "fuzz");
    (void)to_bgr(m, "fuzz");
  } catch (const frontier_seg::Error&) {
  }
  return 0;
}

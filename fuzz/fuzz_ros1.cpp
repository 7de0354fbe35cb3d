// The ROS 1 bag reader (records, index, chunks, ROS 1 serialisation) on arbitrary bytes.
#include "fuzz_bag_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace frontier_seg::bag;
  try {
    auto r = open_ros1(memory_source(data, size, "fuzz.bag"));
    drain_bag(*r);
  } catch (const frontier_seg::Error&) {
  }
  return 0;
}

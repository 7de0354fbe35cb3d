// The MCAP reader (summary, chunk indexes, chunks, streaming) on arbitrary bytes: errors, never crashes.
#include "fuzz_bag_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace frontier_seg::bag;
  try {
    auto r = open_mcap(memory_source(data, size, "fuzz.mcap"));
    drain_bag(*r);
  } catch (const frontier_seg::Error&) {
  }
  return 0;
}

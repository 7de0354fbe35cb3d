// Cached window results and frames handed between ranks, read back from disk: corrupt files are
// errors, valid ones round-trip.
#include <cstdint>
#include <string>

#include "frontier_seg/error.hpp"
#include "temporal/window.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  try {
    frontier_seg::WindowResult w = frontier_seg::deserialize_window(bytes, "window.bin");
    if (frontier_seg::serialize(w) != bytes) __builtin_trap();
  } catch (const frontier_seg::Error&) {
  }
  try {
    frontier_seg::FrameFeatures f = frontier_seg::deserialize_frame(bytes, "frame.bin");
    if (frontier_seg::serialize(f) != bytes) __builtin_trap();
  } catch (const frontier_seg::Error&) {
  }
  return 0;
}

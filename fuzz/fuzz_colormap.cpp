#include <cstdint>
#include <string>

#include "frontier_seg/error.hpp"
#include "metrics/ground_truth.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    auto m = frontier_seg::parse_colormap(std::string(reinterpret_cast<const char*>(data), size), "fuzz.txt");
    for (const auto& e : m)
      if (e.id < 0 || e.id > 255) __builtin_trap();  // the parser promises ids in 0..255
  } catch (const frontier_seg::Error&) {
  }
  return 0;
}

#include <cstdint>
#include <string>

#include "frontier_seg/error.hpp"
#include "io/frame_source.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    auto paths = frontier_seg::parse_list_file(std::string(reinterpret_cast<const char*>(data), size), "/data/list.txt");
    auto names = frontier_seg::unique_names(paths);
    if (names.size() != paths.size()) __builtin_trap();
  } catch (const frontier_seg::Error&) {
  }
  return 0;
}

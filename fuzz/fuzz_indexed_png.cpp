// Palette-indexed / grey PNG annotations (YCOR): decoding never crashes, and what decodes has one
// index per pixel.
#include <cstdint>
#include <string>
#include <vector>

#include "frontier_seg/error.hpp"
#include "io/indexed_png.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    int w = 0, h = 0;
    std::vector<std::uint8_t> palette;
    const std::vector<std::uint8_t> idx = frontier_seg::parse_png_indices(data, size, "fuzz.png", w, h, &palette);
    if (w <= 0 || h <= 0 || idx.size() != static_cast<std::size_t>(w) * static_cast<std::size_t>(h) || palette.size() % 3 != 0)
      __builtin_trap();
  } catch (const frontier_seg::Error&) {
  }
  return 0;
}

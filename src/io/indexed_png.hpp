#pragma once
// Palette-indexed PNG annotations (YCOR and others): the index values are the class ids. OpenCV's
// decoder always expands a palette to colours, so these are read with libpng directly.
#include <cstdint>
#include <string>
#include <vector>

namespace frontier_seg {

/// Reads a PNG whose pixels are 1/2/4/8-bit palette indices or 8-bit grey values and returns them
/// as one byte per pixel, row-major. Throws Error(Input) naming the file for anything else (colour,
/// 16-bit, alpha) or a damaged file. `palette` (may be null) receives the PLTE entries as RGB.
std::vector<std::uint8_t> read_png_indices(const std::string& path, int& width, int& height,
                                           std::vector<std::uint8_t>* palette = nullptr);
/// The same for a PNG held in memory; `name` is the file errors name.
std::vector<std::uint8_t> parse_png_indices(const std::uint8_t* data, std::size_t size, const std::string& name, int& width,
                                            int& height, std::vector<std::uint8_t>* palette = nullptr);

}  // namespace frontier_seg

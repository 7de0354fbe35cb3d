#pragma once
/// @file image.hpp
/// Plain image buffers used at the public API boundary (no OpenCV types needed by callers).
#include <cstddef>
#include <cstdint>
#include <vector>

namespace frontier_seg {

/// Channel order of an 8-bit interleaved image.
enum class PixelFormat { RGB8, BGR8, GRAY8 };

/// A non-owning view of an 8-bit interleaved image.
/// `data` points at row 0; row y starts at `data + y * stride` (bytes). The caller keeps the
/// memory alive for the duration of the call it is passed to.
struct ImageView {
  int width = 0;
  int height = 0;
  std::size_t stride = 0;  ///< bytes per row, >= width * channels()
  PixelFormat format = PixelFormat::RGB8;
  const std::uint8_t* data = nullptr;
  int channels() const { return format == PixelFormat::GRAY8 ? 1 : 3; }
};

/// An owned label map: width * height cluster ids, row-major.
struct LabelMap {
  int width = 0;
  int height = 0;
  std::vector<std::uint16_t> labels;
};

}  // namespace frontier_seg

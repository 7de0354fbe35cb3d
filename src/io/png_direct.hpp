#pragma once
// The common frame PNG (8-bit grey, RGB or RGBA, not interlaced) decoded without libpng: libdeflate
// inflates the IDAT stream whole and the rows are unfiltered straight into the Mat. 160 CamVid
// frames (480 x 360 RGB, mostly Paeth rows): libpng + zlib 3.9 ms a frame, this 1.7 ms, the same
// pixels. Anything else, and any file this path finds the least thing wrong with, is left to
// libpng, which decides as before (the caller's decode_png).
#include <cstddef>
#include <cstdint>

#include <opencv2/core.hpp>

#include "io/image_codec.hpp"

namespace frontier_seg {

/// True with `out` set when the file took this path: the pixels libpng gives with OpenCV 4.6's
/// transforms for `mode`. False leaves `out` alone.
bool decode_png_direct(const std::uint8_t* data, std::size_t size, ImageRead mode, cv::Mat& out);

/// One PNG row unfiltered (filter type 0-4 of the PNG specification; bpp 1-8 bytes per pixel, prev
/// the unfiltered row above, zeros for the first; the three rows distinct, and readable and
/// writable one byte past n). False for another filter type or bpp.
bool png_unfilter_row(int type, const std::uint8_t* in, const std::uint8_t* prev, std::uint8_t* out, std::size_t n, int bpp);

}  // namespace frontier_seg

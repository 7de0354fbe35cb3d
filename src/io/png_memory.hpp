#pragma once
// libpng reading from a buffer: the read callback both PNG readers (indexed_png, image_codec) use.
#include <png.h>

#include <cstdint>
#include <cstring>

namespace frontier_seg {

struct PngMemory {
  const std::uint8_t* data = nullptr;
  std::size_t size = 0, pos = 0;
};

/// Whether every chunk of a PNG held whole in memory (signature included) fits in it, up to IEND.
/// libpng allocates an ancillary chunk (sPLT, text, profiles) at its declared length before
/// reading it, and a length past the end of the data only reads as a warning there: a 111-byte
/// file declaring an sPLT of 0x73737373 bytes took 1.9 GB (found by fuzz_indexed_png). A chunk
/// that runs past the end can never be read, so such a file is refused before libpng sees it.
inline bool png_chunks_fit(const std::uint8_t* data, std::size_t size) {
  std::size_t pos = 8;
  while (size - pos >= 8) {
    const std::uint64_t n = png_get_uint_32(data + pos);
    if (n + 12 > size - pos) return false;
    if (std::memcmp(data + pos + 4, "IEND", 4) == 0) return true;
    pos += static_cast<std::size_t>(n) + 12;
  }
  return true;  // ends early: libpng says so, with its own message
}

/// png_set_read_fn(png, &memory, png_read_memory): a read past the end is png_error.
inline void png_read_memory(png_structp png, png_bytep out, png_size_t n) {
  auto* m = static_cast<PngMemory*>(png_get_io_ptr(png));
  if (n > m->size - m->pos) png_error(png, "file ends early (truncated)");
  std::memcpy(out, m->data + m->pos, n);
  m->pos += n;
}

}  // namespace frontier_seg

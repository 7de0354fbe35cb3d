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

/// png_set_read_fn(png, &memory, png_read_memory): a read past the end is png_error.
inline void png_read_memory(png_structp png, png_bytep out, png_size_t n) {
  auto* m = static_cast<PngMemory*>(png_get_io_ptr(png));
  if (n > m->size - m->pos) png_error(png, "file ends early (truncated)");
  std::memcpy(out, m->data + m->pos, n);
  m->pos += n;
}

}  // namespace frontier_seg

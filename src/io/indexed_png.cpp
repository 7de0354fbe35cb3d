#include "io/indexed_png.hpp"

#include <png.h>

#include <csetjmp>
#include <cstring>

#include "frontier_seg/error.hpp"
#include "io/atomic_file.hpp"
#include "io/png_memory.hpp"

namespace frontier_seg {

namespace {

struct PngRead {
  png_structp png = nullptr;
  png_infop info = nullptr;
  std::string message;
  PngMemory src;
  bool wrong_kind = false;  // a valid PNG of a kind we do not read (colour, 16-bit), not a damaged one
  ~PngRead() { png_destroy_read_struct(&png, info ? &info : nullptr, nullptr); }
};

extern "C" void on_png_error(png_structp png, png_const_charp msg) {
  auto* r = static_cast<PngRead*>(png_get_error_ptr(png));
  r->message = msg ? msg : "libpng error";
  std::longjmp(png_jmpbuf(png), 1);
}
extern "C" void on_png_warning(png_structp, png_const_charp) {}

}  // namespace

std::vector<std::uint8_t> read_png_indices(const std::string& path, int& width, int& height,
                                           std::vector<std::uint8_t>* palette) {
  std::string bytes;
  try {
    bytes = read_file(path);
  } catch (const Error&) {
    throw Error(ErrorKind::Input, path, "cannot open annotation image");
  }
  return parse_png_indices(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size(), path, width, height, palette);
}

std::vector<std::uint8_t> parse_png_indices(const std::uint8_t* data, std::size_t size, const std::string& path, int& width,
                                            int& height, std::vector<std::uint8_t>* palette) {
  if (size < 8 || png_sig_cmp(data, 0, 8) != 0)
    throw Error(ErrorKind::Input, path, "not a PNG file (expected a palette-indexed or 8-bit grey PNG)");
  if (!png_chunks_fit(data, size)) throw Error(ErrorKind::Input, path, "damaged PNG: a chunk's length runs past the end of the file");
  PngRead r;
  r.src.data = data;
  r.src.size = size;
  r.src.pos = 8;
  r.png = png_create_read_struct(PNG_LIBPNG_VER_STRING, &r, on_png_error, on_png_warning);
  if (!r.png) throw Error(ErrorKind::Input, path, "libpng could not start");
  r.info = png_create_info_struct(r.png);
  if (!r.info) throw Error(ErrorKind::Input, path, "libpng could not start");
  std::vector<std::uint8_t> out;
  std::vector<png_bytep> rows;
  // Nothing with a destructor is created between setjmp and a longjmp back to it.
  if (setjmp(png_jmpbuf(r.png))) throw Error(ErrorKind::Input, path, r.wrong_kind ? r.message : "damaged PNG: " + r.message);
  png_set_read_fn(r.png, &r.src, png_read_memory);
  png_set_sig_bytes(r.png, 8);
  // Bounded by what a label image can be: a damaged header must not ask for gigabytes.
  png_set_user_limits(r.png, 1u << 16, 1u << 16);
  png_read_info(r.png, r.info);
  const png_uint_32 w = png_get_image_width(r.png, r.info), h = png_get_image_height(r.png, r.info);
  const int depth = png_get_bit_depth(r.png, r.info), type = png_get_color_type(r.png, r.info);
  if (!(type == PNG_COLOR_TYPE_PALETTE || (type == PNG_COLOR_TYPE_GRAY && depth <= 8))) {
    r.wrong_kind = true;
    png_error(r.png, type == PNG_COLOR_TYPE_GRAY ? "expected palette indices or 8-bit grey ids, got a 16-bit grey image"
                                                 : "expected palette indices or 8-bit grey ids, got a colour image");
  }
  if (static_cast<unsigned long long>(w) * h > (1ull << 28)) png_error(r.png, "image too large for an annotation");
  if (palette) {
    palette->clear();
    png_colorp plte = nullptr;
    int n = 0;
    if (type == PNG_COLOR_TYPE_PALETTE && png_get_PLTE(r.png, r.info, &plte, &n))
      for (int i = 0; i < n; ++i) palette->insert(palette->end(), {plte[i].red, plte[i].green, plte[i].blue});
  }
  if (depth < 8) png_set_packing(r.png);  // one index per byte, values unscaled (unlike expand_gray_1_2_4_to_8)
  png_read_update_info(r.png, r.info);
  out.resize(static_cast<std::size_t>(w) * h);
  rows.resize(h);
  for (png_uint_32 y = 0; y < h; ++y) rows[y] = out.data() + static_cast<std::size_t>(y) * w;
  png_read_image(r.png, rows.data());
  png_read_end(r.png, nullptr);
  width = static_cast<int>(w);
  height = static_cast<int>(h);
  return out;
}

}  // namespace frontier_seg

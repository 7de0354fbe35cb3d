#include "io/image_codec.hpp"

#include <cctype>
#include <csetjmp>
#include <cstdio>
#include <cstring>

#include <jpeglib.h>
#include <png.h>

#include <opencv2/imgcodecs.hpp>  // the IMREAD_ / IMWRITE_ constants only: nothing of imgcodecs is linked

#include "frontier_seg/error.hpp"
#include "io/atomic_file.hpp"
#include "io/opencv_module.hpp"
#include "io/png_direct.hpp"
#include "io/png_memory.hpp"

namespace frontier_seg {

namespace {

using codec_detail::Native;

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "16-bit PNG samples are swapped for a little-endian host");

// imread's own limits (CV_IO_MAX_IMAGE_WIDTH / _HEIGHT / _PIXELS): a larger header goes to OpenCV,
// which refuses it the same way.
bool size_ok(std::uint64_t w, std::uint64_t h) { return w > 0 && h > 0 && w <= (1u << 20) && h <= (1u << 20) && w * h <= (1ull << 30); }

bool is_png(const std::uint8_t* d, std::size_t n) { return n >= 8 && std::memcmp(d, "\x89PNG\r\n\x1a\n", 8) == 0; }
bool is_jpeg(const std::uint8_t* d, std::size_t n) { return n >= 3 && d[0] == 0xFF && d[1] == 0xD8 && d[2] == 0xFF; }

// ---- PNG -----------------------------------------------------------------------------------

// The library never prints: errors end the decode without a message (the caller names the file),
// warnings change no pixel.
void png_fail(png_structp png, png_const_charp) { png_longjmp(png, 1); }
void png_quiet(png_structp, png_const_charp) {}

// The transforms of OpenCV 4.6's PngDecoder for the Mat type imread picks.
Native decode_png_with_libpng(const std::uint8_t* data, std::size_t size, ImageRead mode, cv::Mat& out) {
  png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, nullptr, png_fail, png_quiet);
  if (!png) return Native::declined;
  png_infop info = png_create_info_struct(png), end = png_create_info_struct(png);
  PngMemory src{data, size, 0};
  cv::Mat img;
  std::vector<png_bytep> rows;
  volatile bool ok = false;  // set after the last call that may longjmp
  volatile bool failed = false;
  if (info && end && setjmp(png_jmpbuf(png)) == 0) {
    png_set_read_fn(png, &src, png_read_memory);
    png_read_info(png, info);
    png_uint_32 w = 0, h = 0;
    int depth = 0, ctype = 0;
    png_get_IHDR(png, info, &w, &h, &depth, &ctype, nullptr, nullptr, nullptr);
    // An eXIf chunk may carry an orientation imread applies: left to OpenCV.
    if (size_ok(w, h) && !png_get_valid(png, info, PNG_INFO_eXIf)) {
      int type = CV_8UC3;
      if (mode == ImageRead::unchanged) {
        int cn = 1;
        if (ctype == PNG_COLOR_TYPE_RGB || ctype == PNG_COLOR_TYPE_PALETTE) {
          png_bytep trans = nullptr;
          int n_trans = 0;
          png_color_16p trans_values = nullptr;
          png_get_tRNS(png, info, &trans, &n_trans, &trans_values);
          cn = n_trans > 0 ? 4 : 3;
        } else if (ctype == PNG_COLOR_TYPE_GRAY_ALPHA || ctype == PNG_COLOR_TYPE_RGB_ALPHA) {
          cn = 4;
        }
        type = CV_MAKETYPE(depth == 16 ? CV_16U : CV_8U, cn);
      }
      img.create(static_cast<int>(h), static_cast<int>(w), type);
      const bool color = img.channels() > 1;
      if (img.depth() == CV_8U && depth == 16) png_set_strip_16(png);
      else png_set_swap(png);
      if (img.channels() < 4) png_set_strip_alpha(png);
      else png_set_tRNS_to_alpha(png);
      if (ctype == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(png);
      if ((ctype & PNG_COLOR_MASK_COLOR) == 0 && depth < 8) png_set_expand_gray_1_2_4_to_8(png);
      if ((ctype & PNG_COLOR_MASK_COLOR) && color) png_set_bgr(png);
      else if (color) png_set_gray_to_rgb(png);
      else if (ctype & PNG_COLOR_MASK_COLOR) png_set_rgb_to_gray(png, 1, 0.299, 0.587);
      png_set_interlace_handling(png);
      png_read_update_info(png, info);
      if (png_get_rowbytes(png, info) == img.cols * img.elemSize()) {
        rows.resize(h);
        for (png_uint_32 y = 0; y < h; ++y) rows[y] = img.ptr<png_byte>(static_cast<int>(y));
        png_read_image(png, rows.data());
        png_read_end(png, end);
        ok = true;
      }
    }
  } else {
    failed = info && end;  // libpng's error, jumped back to the setjmp
  }
  png_destroy_read_struct(&png, info ? &info : nullptr, end ? &end : nullptr);
  if (ok) out = img;
  return ok ? Native::decoded : failed ? Native::failed : Native::declined;
}

// `direct`: the common frame PNG without libpng first (png_direct.hpp).
Native decode_png(const std::uint8_t* data, std::size_t size, ImageRead mode, cv::Mat& out, bool direct) {
  if (!png_chunks_fit(data, size)) return Native::failed;  // undecodable, and libpng would allocate its length
  if (direct && decode_png_direct(data, size, mode, out)) return Native::decoded;
  return decode_png_with_libpng(data, size, mode, out);
}

struct PngSink {
  std::vector<std::uint8_t>* out;
};
void png_write_mem(png_structp png, png_bytep d, png_size_t n) {
  auto* s = static_cast<PngSink*>(png_get_io_ptr(png));
  s->out->insert(s->out->end(), d, d + n);
}
void png_flush_mem(png_structp) {}

// OpenCV 4.6's PngEncoder: its parameters, its defaults (no level given: SUB filter, level 1),
// RLE unless a compression level resets it.
bool encode_png(const cv::Mat& img, std::vector<std::uint8_t>& out, const std::vector<int>& params) {
  if ((img.depth() != CV_8U && img.depth() != CV_16U) || (img.channels() != 1 && img.channels() != 3 && img.channels() != 4)) return false;
  volatile int lv = -1, st = cv::IMWRITE_PNG_STRATEGY_RLE;  // volatile: live across setjmp
  for (std::size_t i = 0; i + 1 < params.size(); i += 2) {
    if (params[i] == cv::IMWRITE_PNG_COMPRESSION) {
      st = cv::IMWRITE_PNG_STRATEGY_DEFAULT;
      lv = std::min(std::max(params[i + 1], 0), 9);
    } else if (params[i] == cv::IMWRITE_PNG_STRATEGY) {
      st = params[i + 1];
    } else {
      return false;  // bilevel and the rest: OpenCV's
    }
  }
  const int level = lv, strategy = st;
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, png_fail, png_quiet);
  if (!png) return false;
  png_infop info = png_create_info_struct(png);
  std::vector<std::uint8_t> buf;
  PngSink sink{&buf};
  std::vector<png_bytep> rows(static_cast<std::size_t>(img.rows));
  for (int y = 0; y < img.rows; ++y) rows[static_cast<std::size_t>(y)] = const_cast<png_bytep>(img.ptr<png_byte>(y));
  volatile bool ok = false;  // set after the last call that may longjmp
  if (info && setjmp(png_jmpbuf(png)) == 0) {
    png_set_write_fn(png, &sink, png_write_mem, png_flush_mem);
    if (level >= 0) {
      png_set_compression_level(png, level);
    } else {
      png_set_filter(png, PNG_FILTER_TYPE_BASE, PNG_FILTER_SUB);
      png_set_compression_level(png, 1);  // Z_BEST_SPEED
    }
    png_set_compression_strategy(png, strategy);
    const int cn = img.channels();
    png_set_IHDR(png, info, static_cast<png_uint_32>(img.cols), static_cast<png_uint_32>(img.rows), img.depth() == CV_8U ? 8 : 16,
                 cn == 1 ? PNG_COLOR_TYPE_GRAY : cn == 3 ? PNG_COLOR_TYPE_RGB : PNG_COLOR_TYPE_RGBA, PNG_INTERLACE_NONE,
                 PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    png_write_info(png, info);
    png_set_bgr(png);
    png_set_swap(png);
    png_write_image(png, rows.data());
    png_write_end(png, info);
    ok = true;
  }
  png_destroy_write_struct(&png, info ? &info : nullptr);
  if (ok) out.swap(buf);
  return ok;
}

// ---- JPEG ----------------------------------------------------------------------------------

struct JpegError {
  jpeg_error_mgr mgr;
  std::jmp_buf jump;
};
void jpeg_fail(j_common_ptr c) { std::longjmp(reinterpret_cast<JpegError*>(c->err)->jump, 1); }
void jpeg_quiet(j_common_ptr) {}

std::uint32_t get_u(const std::uint8_t* p, int bytes, bool big) {
  std::uint32_t v = 0;
  for (int i = 0; i < bytes; ++i) v |= static_cast<std::uint32_t>(p[big ? i : bytes - 1 - i]) << (8 * (bytes - 1 - i));
  return v;
}

// The orientation tag of IFD0 in the first APP1 marker, as OpenCV's ExifReader finds it: 1 when
// there is none, 0 when the block is malformed (then the file goes to OpenCV, whose reader decides).
int exif_orientation(jpeg_decompress_struct& c) {
  jpeg_saved_marker_ptr m = c.marker_list;
  while (m && m->marker != JPEG_APP0 + 1) m = m->next;
  if (!m || m->data_length <= 6) return 1;
  const std::uint8_t* t = m->data + 6;
  const std::size_t n = m->data_length - 6;
  if (n < 8) return 0;
  bool big;
  if (t[0] == 'I' && t[1] == 'I') big = false;
  else if (t[0] == 'M' && t[1] == 'M') big = true;
  else return 1;  // not TIFF (an XMP block): no orientation
  if (get_u(t + 2, 2, big) != 0x2A) return 1;
  const std::uint32_t ifd = get_u(t + 4, 4, big);
  if (ifd > n - 2) return 0;
  const std::uint32_t entries = get_u(t + ifd, 2, big);
  if (ifd + 2 + std::uint64_t{entries} * 12 > n) return 0;
  for (std::uint32_t e = 0; e < entries; ++e) {
    const std::uint8_t* p = t + ifd + 2 + e * 12;
    if (get_u(p, 2, big) == 0x0112) return get_u(p + 2, 2, big) == 3 ? static_cast<int>(get_u(p + 8, 2, big)) : 0;  // a SHORT
  }
  return 1;
}

// ApplyExifOrientation of OpenCV's loadsave.cpp.
void orient(cv::Mat& img, int o) {
  switch (o) {
    case 2: cv::flip(img, img, 1); break;
    case 3: cv::flip(img, img, -1); break;
    case 4: cv::flip(img, img, 0); break;
    case 5: cv::transpose(img, img); break;
    case 6: cv::transpose(img, img); cv::flip(img, img, 1); break;
    case 7: cv::transpose(img, img); cv::flip(img, img, -1); break;
    case 8: cv::transpose(img, img); cv::flip(img, img, 0); break;
    default: break;
  }
}

// OpenCV 4.6's JpegDecoder: libjpeg's defaults (islow DCT, fancy upsampling) straight into BGR;
// unchanged, a one-component file stays grey and no EXIF orientation applies (imread's rule).
// CMYK / YCCK and Motion-JPEG without Huffman tables (OpenCV loads its own) go to OpenCV.
Native decode_jpeg(const std::uint8_t* data, std::size_t size, ImageRead mode, cv::Mat& out) {
  jpeg_decompress_struct c;
  JpegError err;
  c.err = jpeg_std_error(&err.mgr);
  err.mgr.error_exit = jpeg_fail;
  err.mgr.output_message = jpeg_quiet;
  cv::Mat img;
  int orientation = 1;
  volatile bool ok = false;  // set after the last call that may longjmp
  volatile bool failed = false;
  jpeg_create_decompress(&c);
  if (setjmp(err.jump) == 0) {
    jpeg_mem_src(&c, data, static_cast<unsigned long>(size));
    jpeg_save_markers(&c, JPEG_APP0 + 1, 0xffff);
    jpeg_read_header(&c, TRUE);
    const bool mjpeg = !c.ac_huff_tbl_ptrs[0] && !c.ac_huff_tbl_ptrs[1] && !c.dc_huff_tbl_ptrs[0] && !c.dc_huff_tbl_ptrs[1];
    if (mode == ImageRead::color) orientation = exif_orientation(c);
    if (c.num_components != 4 && !mjpeg && orientation != 0 && size_ok(c.image_width, c.image_height)) {
      const bool gray = mode == ImageRead::unchanged && c.num_components == 1;
      c.out_color_space = gray ? JCS_GRAYSCALE : JCS_EXT_BGR;
      c.out_color_components = gray ? 1 : 3;
      jpeg_start_decompress(&c);
      img.create(static_cast<int>(c.output_height), static_cast<int>(c.output_width), gray ? CV_8UC1 : CV_8UC3);
      while (c.output_scanline < c.output_height) {
        JSAMPROW row = img.ptr<JSAMPLE>(static_cast<int>(c.output_scanline));
        jpeg_read_scanlines(&c, &row, 1);
      }
      jpeg_finish_decompress(&c);
      ok = true;
    }
  } else {
    failed = true;  // libjpeg's error, jumped back to the setjmp
  }
  jpeg_destroy_decompress(&c);
  if (!ok) return failed ? Native::failed : Native::declined;
  orient(img, orientation);
  out = img;
  return Native::decoded;
}

// OpenCV 4.6's JpegEncoder with only a quality given (default 95): libjpeg's defaults, baseline
// quantisation tables, BGR in.
bool encode_jpeg(const cv::Mat& img, std::vector<std::uint8_t>& out, const std::vector<int>& params) {
  if (img.depth() != CV_8U || (img.channels() != 1 && img.channels() != 3)) return false;
  volatile int q = 95;  // volatile: live across setjmp
  for (std::size_t i = 0; i + 1 < params.size(); i += 2) {
    if (params[i] == cv::IMWRITE_JPEG_QUALITY) q = std::min(std::max(params[i + 1], 0), 100);
    else return false;  // progressive, optimised, restart intervals...: OpenCV's
  }
  const int quality = q;
  jpeg_compress_struct c;
  JpegError err;
  c.err = jpeg_std_error(&err.mgr);
  err.mgr.error_exit = jpeg_fail;
  err.mgr.output_message = jpeg_quiet;
  unsigned char* mem = nullptr;
  unsigned long mem_size = 0;
  volatile bool ok = false;  // set after the last call that may longjmp
  jpeg_create_compress(&c);
  if (setjmp(err.jump) == 0) {
    jpeg_mem_dest(&c, &mem, &mem_size);
    c.image_width = static_cast<JDIMENSION>(img.cols);
    c.image_height = static_cast<JDIMENSION>(img.rows);
    c.input_components = img.channels();
    c.in_color_space = img.channels() == 3 ? JCS_EXT_BGR : JCS_GRAYSCALE;
    jpeg_set_defaults(&c);
    c.restart_interval = 0;
    jpeg_set_quality(&c, quality, TRUE);
    jpeg_start_compress(&c, TRUE);
    while (c.next_scanline < c.image_height) {
      JSAMPROW row = const_cast<JSAMPROW>(img.ptr<JSAMPLE>(static_cast<int>(c.next_scanline)));
      jpeg_write_scanlines(&c, &row, 1);
    }
    jpeg_finish_compress(&c);
    ok = true;
  }
  jpeg_destroy_compress(&c);
  if (ok) out.assign(mem, mem + mem_size);
  std::free(mem);
  return ok;
}

int opencv_flags(ImageRead mode) { return mode == ImageRead::color ? cv::IMREAD_COLOR : cv::IMREAD_UNCHANGED; }

std::string lower(std::string s) {
  for (char& ch : s) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  return s;
}

}  // namespace

namespace codec_detail {

Native decode_png_libpng(const std::uint8_t* data, std::size_t size, ImageRead mode, cv::Mat& out) {
  return is_png(data, size) ? decode_png(data, size, mode, out, false) : Native::declined;
}

Native decode_native(const std::uint8_t* data, std::size_t size, ImageRead mode, cv::Mat& out) {
  if (is_png(data, size)) return decode_png(data, size, mode, out, true);
  if (is_jpeg(data, size)) return decode_jpeg(data, size, mode, out);
  return Native::declined;
}

bool encode_native(const std::string& ext, const cv::Mat& image, std::vector<std::uint8_t>& out, const std::vector<int>& params) {
  const std::string e = lower(ext);
  if (image.empty()) return false;
  if (e == ".png") return encode_png(image, out, params);
  if (e == ".jpg" || e == ".jpeg" || e == ".jpe") return encode_jpeg(image, out, params);
  return false;
}

}  // namespace codec_detail

cv::Mat decode_image(const std::uint8_t* data, std::size_t size, ImageRead mode) {
  cv::Mat img;
  if (size == 0) return img;
  const codec_detail::Native got = codec_detail::decode_native(data, size, mode, img);
  if (got != codec_detail::Native::declined) return img;
  // Other formats, and the variants the native path leaves: OpenCV decides.
  return opencv_module("decoding an image that is not a plain PNG / JPEG").imdecode(data, size, opencv_flags(mode));
}

cv::Mat read_image(const std::string& path, ImageRead mode) {
  std::string bytes;
  try {
    bytes = read_file(path);
  } catch (const Error&) {
    return {};  // as imread: the caller names the file and the problem
  }
  cv::Mat img;
  const auto* data = reinterpret_cast<const std::uint8_t*>(bytes.data());
  if (bytes.empty()) return img;
  if (codec_detail::decode_native(data, bytes.size(), mode, img) != codec_detail::Native::declined) return img;
  // imread itself, not imdecode of the bytes: the two differ on a truncated JPEG (OpenCV's memory
  // source suspends where its file source ends the data as libjpeg's does, which ours follows).
  return opencv_module("reading an image that is not a plain PNG / JPEG").imread(path, opencv_flags(mode));
}

bool encode_image(const std::string& ext, const cv::Mat& image, std::vector<std::uint8_t>& out, const std::vector<int>& params) {
  if (codec_detail::encode_native(ext, image, out, params)) return true;
  return opencv_module("writing a " + ext + " image").imencode(ext, image, out, params);
}

}  // namespace frontier_seg

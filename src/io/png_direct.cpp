#include "io/png_direct.hpp"

#include <libdeflate.h>
#include <png.h>  // png_get_uint_32 only: the decoding here is libpng-free

#if defined(__x86_64__)
#include <emmintrin.h>
#endif

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <vector>

namespace frontier_seg {

namespace {

// Buffers kept by the decoding thread between frames: allocated afresh, each frame's inflate
// output faulted its pages in again (0.9 of 1.8 ms per CamVid frame). A frame larger than
// kKeepBytes gives its buffers back after it.
constexpr std::size_t kKeepBytes = std::size_t{64} << 20;
struct Scratch {
  std::vector<std::uint8_t> idat, raw, rows;
  std::unique_ptr<libdeflate_decompressor, void (*)(libdeflate_decompressor*)> inflater{nullptr, libdeflate_free_decompressor};
  void trim() {
    for (auto* v : {&idat, &raw, &rows})
      if (v->capacity() > kKeepBytes) std::vector<std::uint8_t>().swap(*v);
  }
};

}  // namespace

namespace {

#if defined(__x86_64__)
// Paeth for 3- and 4-byte pixels, one pixel's channels at a time in 16-bit lanes (SSE2, every
// x86-64): the row is serial pixel to pixel, not channel to channel. CamVid frames (RGB, mostly
// Paeth rows): 0.6 ms of unfiltering a frame with the scalar loop, 0.3 ms with this. Each pixel is
// read and written as 4 bytes: for 3-byte pixels the rows carry one byte of slack (the caller's).
template <int B>
void paeth_sse2(const std::uint8_t* in, const std::uint8_t* prev, std::uint8_t* out, std::size_t n) {
  const __m128i zero = _mm_setzero_si128();
  auto load = [&](const std::uint8_t* p) {
    std::int32_t v;
    std::memcpy(&v, p, 4);
    return _mm_unpacklo_epi8(_mm_cvtsi32_si128(v), zero);
  };
  auto abs16 = [&](__m128i v) { return _mm_max_epi16(v, _mm_sub_epi16(zero, v)); };
  __m128i a = zero, c = zero;
  for (std::size_t i = 0; i + B <= n; i += B) {
    const __m128i b = load(prev + i), d = load(in + i);
    const __m128i da = _mm_sub_epi16(b, c), db = _mm_sub_epi16(a, c);
    const __m128i pa = abs16(da), pb = abs16(db), pc = abs16(_mm_add_epi16(da, db));
    const __m128i least = _mm_min_epi16(pc, _mm_min_epi16(pa, pb));
    const __m128i take_a = _mm_cmpeq_epi16(pa, least), take_b = _mm_andnot_si128(take_a, _mm_cmpeq_epi16(pb, least));
    const __m128i pred = _mm_or_si128(_mm_and_si128(take_a, a),
                                      _mm_or_si128(_mm_and_si128(take_b, b), _mm_andnot_si128(_mm_or_si128(take_a, take_b), c)));
    const __m128i x = _mm_and_si128(_mm_add_epi16(d, pred), _mm_set1_epi16(0xff));
    const std::int32_t v = _mm_cvtsi128_si32(_mm_packus_epi16(x, x));
    std::memcpy(out + i, &v, 4);
    a = x;
    c = b;
  }
}
#endif

// B bytes per pixel known at compile time and the rows declared unaliased: with bpp a run-time
// value the Paeth loop reloaded every byte (1.45 ms of a CamVid frame's 2.7, against 0.6 now).
template <int B>
void unfilter(int type, const std::uint8_t* __restrict in, const std::uint8_t* __restrict prev, std::uint8_t* __restrict out,
              std::size_t n) {
  const std::size_t b = static_cast<std::size_t>(B), head = std::min(n, b);
  switch (type) {
    case 0:
      std::memcpy(out, in, n);
      break;
    case 1:
      std::memcpy(out, in, head);
      for (std::size_t i = b; i < n; ++i) out[i] = static_cast<std::uint8_t>(in[i] + out[i - b]);
      break;
    case 2:
      for (std::size_t i = 0; i < n; ++i) out[i] = static_cast<std::uint8_t>(in[i] + prev[i]);
      break;
    case 3:
      for (std::size_t i = 0; i < head; ++i) out[i] = static_cast<std::uint8_t>(in[i] + (prev[i] >> 1));
      for (std::size_t i = b; i < n; ++i) out[i] = static_cast<std::uint8_t>(in[i] + ((out[i - b] + prev[i]) >> 1));
      break;
    default:
#if defined(__x86_64__)
      if constexpr (B == 3 || B == 4) {
        paeth_sse2<B>(in, prev, out, n);
        break;
      }
#endif
      // Branch-free Paeth: p = a + b - c, so |p - a| = |b - c|, |p - b| = |a - c|, |p - c| =
      // |a + b - 2c|; ties go to a, then b, as the specification orders them.
      for (std::size_t i = 0; i < head; ++i) out[i] = static_cast<std::uint8_t>(in[i] + prev[i]);
      for (std::size_t i = b; i < n; ++i) {
        const int a = out[i - b], up = prev[i], c = prev[i - b];
        const int da = up - c, db = a - c;
        const int pa = da < 0 ? -da : da, pb = db < 0 ? -db : db, pc = da + db < 0 ? -(da + db) : da + db;
        const int pred = pa <= pb && pa <= pc ? a : pb <= pc ? up : c;
        out[i] = static_cast<std::uint8_t>(in[i] + pred);
      }
  }
}

}  // namespace

bool png_unfilter_row(int type, const std::uint8_t* in, const std::uint8_t* prev, std::uint8_t* out, std::size_t n, int bpp) {
  if (type < 0 || type > 4 || bpp < 1 || bpp > 8) return false;
  switch (bpp) {
    case 1: unfilter<1>(type, in, prev, out, n); break;
    case 2: unfilter<2>(type, in, prev, out, n); break;
    case 3: unfilter<3>(type, in, prev, out, n); break;
    case 4: unfilter<4>(type, in, prev, out, n); break;
    case 5: unfilter<5>(type, in, prev, out, n); break;
    case 6: unfilter<6>(type, in, prev, out, n); break;
    case 7: unfilter<7>(type, in, prev, out, n); break;
    default: unfilter<8>(type, in, prev, out, n); break;
  }
  return true;
}

bool decode_png_direct(const std::uint8_t* data, std::size_t size, ImageRead mode, cv::Mat& out) {
  if (size < 8 + 25 || std::memcmp(data, "\x89PNG\r\n\x1a\n", 8) != 0) return false;
  // IHDR first, 13 bytes: 8-bit grey (0), RGB (2) or RGBA (6), deflate, filter method 0, no
  // interlace; within libpng's default user limits (1e6 a side) and imread's (2^30 pixels).
  const std::uint8_t* ih = data + 8;
  if (png_get_uint_32(ih) != 13 || std::memcmp(ih + 4, "IHDR", 4) != 0) return false;
  const std::uint32_t w = png_get_uint_32(ih + 8), h = png_get_uint_32(ih + 12);
  const int depth = ih[16], ctype = ih[17];
  if (w == 0 || h == 0 || w > 1000000 || h > 1000000 || static_cast<std::uint64_t>(w) * h > (std::uint64_t{1} << 30)) return false;
  if (depth != 8 || (ctype != 0 && ctype != 2 && ctype != 6) || ih[18] != 0 || ih[19] != 0 || ih[20] != 0) return false;
  const int src_cn = ctype == 0 ? 1 : ctype == 2 ? 3 : 4;

  // The chunk table up to IEND: critical chunks with their CRCs checked (libpng stops at a bad
  // one; it only warns about an ancillary one, and skips it), the IDATs in one run. A palette
  // (allowed beside RGB), transparency, an EXIF orientation or an unknown critical chunk go to
  // libpng.
  // libpng's png_check_chunk_length stops at any chunk over 8 MB, and at an IDAT over that only
  // when it is also longer than the rows and deflate's overhead could need.
  const std::uint64_t row_factor = static_cast<std::uint64_t>(w) * static_cast<std::uint64_t>(src_cn) + 1;
  std::uint64_t idat_limit = static_cast<std::uint64_t>(h) * row_factor;
  idat_limit += 6 + 5 * (idat_limit / std::min<std::uint64_t>(row_factor, 32566) + 1);
  idat_limit = std::max<std::uint64_t>(std::min<std::uint64_t>(idat_limit, 0x7fffffffu), 8000000);

  thread_local Scratch s;
  const std::uint8_t* z = nullptr;
  std::size_t z_size = 0, idats = 0, pos = 8;
  bool in_idat = false, idat_done = false, iend = false;
  while (size - pos >= 12) {
    const std::size_t len = png_get_uint_32(data + pos);
    const std::uint8_t* type = data + pos + 4;
    if (len > size - pos - 12 || len > 0x7fffffffu) return false;
    for (int c = 0; c < 4; ++c)  // libpng stops at a chunk type that is not four letters
      if (!((type[c] >= 'A' && type[c] <= 'Z') || (type[c] >= 'a' && type[c] <= 'z'))) return false;
    const bool critical = (type[0] & 0x20) == 0;
    if (critical && libdeflate_crc32(0, type, len + 4) != png_get_uint_32(type + 4 + len)) return false;
    const bool idat = std::memcmp(type, "IDAT", 4) == 0;
    if (len > (idat ? idat_limit : 8000000)) return false;
    if (idat) {
      if (idat_done) return false;
      if (idats++ == 0) {
        z = type + 4;
        z_size = len;
      } else {
        if (idats == 2) s.idat.assign(z, z + z_size);
        s.idat.insert(s.idat.end(), type + 4, type + 4 + len);
      }
      in_idat = true;
    } else {
      idat_done = idat_done || in_idat;
      if (std::memcmp(type, "IEND", 4) == 0) {
        iend = true;
        break;
      }
      if (pos != 8 && critical) return false;  // a second IHDR, PLTE, an unknown critical chunk
      if (std::memcmp(type, "tRNS", 4) == 0 || std::memcmp(type, "eXIf", 4) == 0) return false;
    }
    pos += len + 12;
  }
  if (!iend || idats == 0) return false;
  if (idats > 1) {
    z = s.idat.data();
    z_size = s.idat.size();
  }

  const std::size_t rowbytes = static_cast<std::size_t>(w) * static_cast<std::size_t>(src_cn);
  const std::size_t raw_size = static_cast<std::size_t>(h) * (rowbytes + 1);
  // Deflate expands at most 1032:1: a header promising more rows than the stream can hold is
  // libpng's to refuse, before this path allocates them.
  if (raw_size / 1032 > z_size + 64) return false;
  if (!s.inflater) s.inflater.reset(libdeflate_alloc_decompressor());
  if (!s.inflater) return false;
  s.raw.resize(raw_size + 8);  // the last row's slack
  std::size_t used = 0, got = 0;
  // The stream must give every row, and no more (libpng's verdict otherwise); data after the end
  // of the stream is ignored, as libpng does.
  if (libdeflate_zlib_decompress_ex(s.inflater.get(), z, z_size, s.raw.data(), raw_size, &used, &got) != LIBDEFLATE_SUCCESS ||
      got != raw_size) {
    s.trim();
    return false;
  }

  const int out_cn = mode == ImageRead::color ? 3 : src_cn;
  cv::Mat img(static_cast<int>(h), static_cast<int>(w), CV_MAKETYPE(CV_8U, out_cn));
  s.rows.assign(2 * rowbytes + 16, 0);  // one byte of slack after each row (png_unfilter_row)
  std::uint8_t* prev = s.rows.data();
  std::uint8_t* cur = prev + rowbytes + 8;
  for (std::size_t y = 0; y < h; ++y) {
    const std::uint8_t* in = s.raw.data() + y * (rowbytes + 1);
    std::uint8_t* dst = img.ptr<std::uint8_t>(static_cast<int>(y));
    if (!png_unfilter_row(in[0], in + 1, prev, cur, rowbytes, src_cn)) {  // a bad filter byte: libpng's error
      s.trim();
      return false;
    }
    // OpenCV's transforms: BGR order, alpha stripped for colour, grey spread to three channels.
    if (src_cn == out_cn && src_cn == 1) {
      std::memcpy(dst, cur, rowbytes);
    } else if (src_cn == 1) {
      for (std::size_t x = 0; x < w; ++x) dst[3 * x] = dst[3 * x + 1] = dst[3 * x + 2] = cur[x];
    } else {
      const std::size_t sc = static_cast<std::size_t>(src_cn), oc = static_cast<std::size_t>(out_cn);
      for (std::size_t x = 0; x < w; ++x) {
        const std::uint8_t* p = cur + sc * x;
        std::uint8_t* q = dst + oc * x;
        q[0] = p[2];
        q[1] = p[1];
        q[2] = p[0];
        if (oc == 4) q[3] = p[3];
      }
    }
    std::swap(prev, cur);
  }
  s.trim();
  out = img;
  return true;
}

}  // namespace frontier_seg

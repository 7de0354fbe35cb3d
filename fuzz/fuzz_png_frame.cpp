// PNG frames: the direct path (src/io/png_direct.hpp) never crashes, and a file it decodes is one
// libpng decodes to the same pixels, in both read modes. Each input's chunk CRCs are put right
// first (a mutation almost never keeps them), so the mutations reach the header, the stream and
// the rows rather than stopping at the CRC check.
#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

#include "io/image_codec.hpp"
#include "io/png_direct.hpp"

namespace {

std::uint32_t crc32(const std::uint8_t* p, std::size_t n) {
  std::uint32_t c = 0xFFFFFFFFu;
  for (std::size_t i = 0; i < n; ++i) {
    c ^= p[i];
    for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
  }
  return c ^ 0xFFFFFFFFu;
}

std::uint32_t be32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) << 24 | static_cast<std::uint32_t>(p[1]) << 16 | static_cast<std::uint32_t>(p[2]) << 8 | p[3];
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace frontier_seg;
  std::vector<std::uint8_t> f(data, data + size);
  for (std::size_t pos = 8; f.size() >= 12 && pos <= f.size() - 12;) {
    const std::size_t len = be32(f.data() + pos);
    if (len > f.size() - pos - 12) break;
    const std::uint32_t c = crc32(f.data() + pos + 4, len + 4);
    for (int k = 0; k < 4; ++k) f[pos + 8 + len + static_cast<std::size_t>(k)] = static_cast<std::uint8_t>(c >> (24 - 8 * k));
    pos += len + 12;
  }
  for (const ImageRead mode : {ImageRead::color, ImageRead::unchanged}) {
    cv::Mat direct, reference;
    if (!decode_png_direct(f.data(), f.size(), mode, direct)) continue;
    if (codec_detail::decode_png_libpng(f.data(), f.size(), mode, reference) != codec_detail::Native::decoded) __builtin_trap();
    if (direct.size() != reference.size() || direct.type() != reference.type()) __builtin_trap();
    for (int y = 0; y < direct.rows; ++y)
      for (std::size_t i = 0; i < direct.cols * direct.elemSize(); ++i)
        if (direct.ptr<std::uint8_t>(y)[i] != reference.ptr<std::uint8_t>(y)[i]) __builtin_trap();
  }
  return 0;
}

#include "io/npy.hpp"

#include <cstring>

#include "frontier_seg/error.hpp"
#include "io/atomic_file.hpp"

namespace frontier_seg {

std::string npy_bytes(const std::vector<std::size_t>& shape, const float* data) {
  std::string dict = "{'descr': '<f4', 'fortran_order': False, 'shape': (";
  std::size_t count = 1;
  for (std::size_t i = 0; i < shape.size(); ++i) {
    dict += std::to_string(shape[i]);
    if (shape.size() == 1 || i + 1 < shape.size()) dict += ",";
    if (i + 1 < shape.size()) dict += " ";
    count *= shape[i];
  }
  dict += "), }";
  // Header padded with spaces so the data starts on a 64-byte boundary, ending in '\n'.
  std::size_t total = 10 + dict.size() + 1;
  std::size_t pad = (64 - total % 64) % 64;
  dict.append(pad, ' ');
  dict += '\n';
  std::string out("\x93NUMPY\x01\x00", 8);
  const std::uint16_t hlen = static_cast<std::uint16_t>(dict.size());
  out += static_cast<char>(hlen & 0xff);
  out += static_cast<char>(hlen >> 8);
  out += dict;
  out.append(reinterpret_cast<const char*>(data), count * sizeof(float));
  return out;
}

void write_npy(const std::string& path, const std::vector<std::size_t>& shape, const float* data) {
  const std::string bytes = npy_bytes(shape, data);
  write_file_atomic(path, bytes.data(), bytes.size());
}

std::vector<float> parse_npy(const std::string& b, std::vector<std::size_t>& shape, const std::string& path) {
  auto bad = [&](const std::string& why) { return Error(ErrorKind::Input, path, "not a float32 .npy file: " + why); };
  if (b.size() < 10 || b.compare(0, 6, "\x93NUMPY") != 0) throw bad("missing magic");
  const int major = static_cast<unsigned char>(b[6]);
  std::size_t hlen, off;
  if (major == 1) {
    hlen = static_cast<unsigned char>(b[8]) | (static_cast<std::size_t>(static_cast<unsigned char>(b[9])) << 8);
    off = 10;
  } else if (major == 2 || major == 3) {
    if (b.size() < 12) throw bad("truncated header");
    hlen = 0;
    for (int i = 0; i < 4; ++i) hlen |= static_cast<std::size_t>(static_cast<unsigned char>(b[8 + i])) << (8 * i);
    off = 12;
  } else {
    throw bad("unsupported version " + std::to_string(major));
  }
  if (hlen > b.size() - off) throw bad("header longer than the file");
  const std::string h = b.substr(off, hlen);
  if (h.find("'descr': '<f4'") == std::string::npos) throw bad("dtype is not '<f4'");
  if (h.find("'fortran_order': False") == std::string::npos) throw bad("not C order");
  std::size_t s = h.find("'shape': (");
  if (s == std::string::npos) throw bad("no shape");
  s += 10;
  std::size_t e = h.find(')', s);
  if (e == std::string::npos) throw bad("unterminated shape");
  shape.clear();
  std::size_t count = 1;
  std::size_t i = s;
  while (i < e) {
    while (i < e && (h[i] == ' ' || h[i] == ',')) ++i;
    if (i >= e) break;
    std::size_t v = 0;
    bool any = false;
    while (i < e && h[i] >= '0' && h[i] <= '9') {
      if (v > (std::size_t(1) << 40)) throw bad("dimension too large");
      v = v * 10 + static_cast<std::size_t>(h[i] - '0');
      ++i;
      any = true;
    }
    if (!any) throw bad("malformed shape");
    shape.push_back(v);
    if (v != 0 && count > (std::size_t(1) << 40) / v) throw bad("array too large");
    count *= v;
  }
  const std::size_t data_off = off + hlen;
  if (b.size() - data_off != count * sizeof(float))
    throw bad("data size " + std::to_string(b.size() - data_off) + " bytes, expected " + std::to_string(count * 4));
  std::vector<float> out(count);
  if (count) std::memcpy(out.data(), b.data() + data_off, count * sizeof(float));
  return out;
}

std::vector<float> read_npy(const std::string& path, std::vector<std::size_t>& shape) {
  return parse_npy(read_file(path), shape, path);
}

}  // namespace frontier_seg

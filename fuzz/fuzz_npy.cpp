// Parsing never crashes, and whatever parses survives a write/read round trip unchanged.
#include <cstdint>
#include <cstring>
#include <string>

#include "frontier_seg/error.hpp"
#include "io/npy.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    std::vector<std::size_t> shape, shape2;
    std::vector<float> v = frontier_seg::parse_npy(std::string(reinterpret_cast<const char*>(data), size), shape, "fuzz.npy");
    if (shape.size() > 32) return 0;
    const std::string again = frontier_seg::npy_bytes(shape, v.data());
    std::vector<float> w = frontier_seg::parse_npy(again, shape2, "again.npy");
    if (shape != shape2 || w.size() != v.size() || (!v.empty() && std::memcmp(v.data(), w.data(), v.size() * 4) != 0))
      __builtin_trap();
  } catch (const frontier_seg::Error&) {
  }
  return 0;
}

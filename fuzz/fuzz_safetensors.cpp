// Any bytes: either a validated file whose every float tensor loads, or an Error — never a crash.
#include <cstdint>

#include "backbones/safetensors.hpp"
#include "frontier_seg/error.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    frontier_seg::SafeTensors st(data, size, "fuzz.safetensors");
    for (const auto& kv : st.tensors()) {
      std::vector<std::int64_t> shape;
      try {
        std::vector<float> v = st.load_any(kv.first, shape);
        volatile float sink = v.empty() ? 0.f : v.back();
        (void)sink;
      } catch (const frontier_seg::Error&) {
      }
    }
  } catch (const frontier_seg::Error&) {
  }
  return 0;
}

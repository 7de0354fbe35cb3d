#include <cstdint>
#include <string>

#include "frontier_seg/error.hpp"
#include "io/run_json.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    frontier_seg::parse_run_frames(std::string(reinterpret_cast<const char*>(data), size), "/out", "/out/run.json");
  } catch (const frontier_seg::Error&) {
  }
  return 0;
}

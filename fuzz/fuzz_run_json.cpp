#include <cstdint>
#include <filesystem>
#include <sstream>
#include <string>

#include "frontier_seg/error.hpp"
#include "io/run_json.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    frontier_seg::parse_run_frames(std::string(reinterpret_cast<const char*>(data), size), "/out", "/out/run.json");
  } catch (const frontier_seg::Error&) {
  }
  // The listing of an earlier run's files, read before a new run removes them: never throws, and
  // whatever the text says, nothing outside labels/ and overlay/ is listed.
  std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
  for (const std::string& f : frontier_seg::previous_run_files(in).files) {
    if (f.rfind("labels/", 0) != 0 && f.rfind("overlay/", 0) != 0) __builtin_trap();
    for (const auto& part : std::filesystem::path(f))
      if (part == "..") __builtin_trap();
  }
  return 0;
}

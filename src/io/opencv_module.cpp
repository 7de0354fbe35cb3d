#include "io/opencv_module.hpp"

#include <dlfcn.h>

#include <filesystem>
#include <mutex>

#include "frontier_seg/error.hpp"

namespace frontier_seg {

namespace {
constexpr const char* kModuleName = "libfrontier_seg_opencv.so";
}

const OpenCvModule& opencv_module(const std::string& needed_for) {
  static std::once_flag once;
  static const OpenCvModule* module = nullptr;
  static std::string path, problem;
  std::call_once(once, [] {
    Dl_info self{};
    path = kModuleName;
    if (dladdr(reinterpret_cast<void*>(&opencv_module), &self) && self.dli_fname)
      path = (std::filesystem::path(self.dli_fname).parent_path() / kModuleName).string();
    void* handle = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
    if (!handle) {
      problem = dlerror();
      // A static libfrontier_seg: next to the program, or wherever its RPATH / LD_LIBRARY_PATH says.
      handle = dlopen(kModuleName, RTLD_NOW | RTLD_LOCAL);
      if (!handle) return;
      path = kModuleName;
    }
    using Entry = const OpenCvModule* (*)();
    const auto entry = reinterpret_cast<Entry>(dlsym(handle, "frontier_seg_opencv_module"));
    const OpenCvModule* m = entry ? entry() : nullptr;
    if (!m || m->abi != kOpenCvModuleAbi) {
      problem = "not a module of this build (expected ABI " + std::to_string(kOpenCvModuleAbi) + ")";
      return;
    }
    module = m;
  });
  if (!module)
    throw Error(ErrorKind::Input, path, "cannot load Frontier-Seg's OpenCV module, needed for " + needed_for + ": " + problem +
                                            " (it is built and installed next to libfrontier_seg)");
  return *module;
}

}  // namespace frontier_seg

#include "io/modules.hpp"

#include <dlfcn.h>

#include <filesystem>
#include <map>
#include <mutex>

#include "frontier_seg/error.hpp"
#include "io/opencv_module.hpp"

namespace frontier_seg {

namespace {

struct Loaded {
  void* handle = nullptr;
  std::string path, problem;
};

Loaded load(const std::string& file) {
  Loaded l;
  Dl_info self{};
  l.path = file;
  if (dladdr(reinterpret_cast<void*>(&module_symbol), &self) && self.dli_fname)
    l.path = (std::filesystem::path(self.dli_fname).parent_path() / file).string();
  l.handle = dlopen(l.path.c_str(), RTLD_NOW | RTLD_LOCAL);
  if (!l.handle) {
    l.problem = dlerror();
    // A static libfrontier_seg: next to the program, or wherever its RPATH / LD_LIBRARY_PATH says.
    if ((l.handle = dlopen(file.c_str(), RTLD_NOW | RTLD_LOCAL))) l.path = file;
  }
  return l;
}

}  // namespace

void* module_symbol(const std::string& file, const char* symbol, const std::string& needed_for) {
  static std::mutex mu;
  static std::map<std::string, Loaded> loaded;
  std::lock_guard<std::mutex> lock(mu);
  auto it = loaded.find(file);
  if (it == loaded.end()) it = loaded.emplace(file, load(file)).first;
  const Loaded& l = it->second;
  void* s = l.handle ? dlsym(l.handle, symbol) : nullptr;
  if (!s)
    throw Error(ErrorKind::Input, l.path, "cannot load Frontier-Seg's module, needed for " + needed_for + ": " +
                                              (l.handle ? std::string("it lacks ") + symbol : l.problem) +
                                              " (it is built and installed next to libfrontier_seg)");
  return s;
}

const OpenCvModule& opencv_module(const std::string& needed_for) {
  using Entry = const OpenCvModule* (*)();
  const auto entry = reinterpret_cast<Entry>(module_symbol("libfrontier_seg_opencv.so", "frontier_seg_opencv_module", needed_for));
  const OpenCvModule* m = entry();
  if (!m || m->abi != kOpenCvModuleAbi)
    throw Error(ErrorKind::Input, "libfrontier_seg_opencv.so",
                "not the OpenCV module of this build (expected ABI " + std::to_string(kOpenCvModuleAbi) + ")");
  return *m;
}

}  // namespace frontier_seg

#include <algorithm>
#include <cstdlib>
#include <filesystem>

#include "backbones/color.hpp"
#include "backbones/onednn.hpp"
#include "frontier_seg/backbone.hpp"
#include "frontier_seg/error.hpp"

namespace fs = std::filesystem;

namespace frontier_seg {

std::unique_ptr<Backbone> make_mobilenetv2(const BackboneOptions& options);
std::unique_ptr<Backbone> make_dinov2(const BackboneOptions& options);

std::vector<std::string> dinov2_weight_candidates() {
  std::vector<fs::path> hubs;
  if (const char* hf = std::getenv("HF_HOME")) hubs.push_back(fs::path(hf) / "hub");
  if (const char* home = std::getenv("HOME")) hubs.push_back(fs::path(home) / ".cache" / "huggingface" / "hub");
  std::vector<std::string> out;
  for (const char* model : {"models--facebook--dinov2-with-registers-base", "models--facebook--dinov2-base"}) {
    for (const auto& hub : hubs) {
      fs::path snaps = hub / model / "snapshots";
      std::error_code ec;
      if (fs::is_directory(snaps, ec)) {
        std::vector<std::string> found;
        for (const auto& e : fs::directory_iterator(snaps, ec)) {
          fs::path f = e.path() / "model.safetensors";
          if (fs::exists(f, ec)) found.push_back(f.string());
        }
        std::sort(found.begin(), found.end());
        out.insert(out.end(), found.begin(), found.end());
      }
    }
  }
  return out;
}

std::unique_ptr<Backbone> make_backbone(const BackboneOptions& options) {
  parse_precision(options.precision);  // a bad value is an error for every backbone
  if (options.name == "color") return std::make_unique<ColorBackbone>();
  if (options.name == "mobilenetv2") return make_mobilenetv2(options);
  if (options.name == "dinov2") return make_dinov2(options);
  throw Error(ErrorKind::InvalidArgument, "", "unknown backbone '" + options.name + "' (expected color, mobilenetv2 or dinov2)");
}

}  // namespace frontier_seg

#pragma once
/// @file backbone.hpp
/// Dense feature extractors (paper step 2) behind one interface.
#include <memory>
#include <string>
#include <vector>

#include "frontier_seg/image.hpp"

namespace frontier_seg {

/// A dense feature map on a grid plus optional global tokens.
/// The grid covers the top-left `extent_w x extent_h` pixels of the input image (for ViTs whose
/// patch size does not divide the image, the uncovered right/bottom border is pooled onto the
/// last column/row of patches); cell (gy, gx) is centred at ((gx+0.5)*extent_w/w, (gy+0.5)*extent_h/h).
struct FeatureMap {
  int h = 0, w = 0, dim = 0;
  int extent_w = 0, extent_h = 0;   ///< pixels covered by the grid, from the top-left corner
  std::vector<float> data;          ///< h * w * dim, row-major (cell-major: data[(y*w+x)*dim + c])
  std::vector<float> cls;           ///< dim floats, or empty when the backbone has no global token
  std::vector<float> registers;     ///< n_registers * dim floats (may be empty)
  int n_registers() const { return dim ? static_cast<int>(registers.size()) / dim : 0; }
};

/// Thread safety: one Backbone instance must not run extract() from two threads at once.
class Backbone {
 public:
  virtual ~Backbone() = default;
  /// Short name as used on the command line ("color", "mobilenetv2", "dinov2").
  virtual std::string name() const = 0;
  /// Human-readable description for run.json (architecture, weights file).
  virtual std::string describe() const = 0;
  /// Feature dimension D of FeatureMap::data.
  virtual int dim() const = 0;
  /// Smallest width/height the backbone accepts.
  virtual int min_input_size() const = 0;
  /// Features of an RGB8 image of any size >= min_input_size().
  virtual FeatureMap extract(const ImageView& rgb) = 0;
  /// Whether the pipeline, left to choose (PipelineParams::overlap_stages = -1), runs a frame's
  /// SLICO on a helper core beside extract(). False for a forward that is long next to SLICO and
  /// uses every core well (a ViT).
  virtual bool overlaps_superpixels() const { return true; }
  /// The arithmetic the forward runs in: "fp32" or "bf16" (BackboneOptions::precision, resolved).
  virtual std::string precision() const { return "fp32"; }
  /// Channel counts of the parts FeatureMap::data concatenates, in order (they sum to dim()): one
  /// part by default; the MobileNetV2 hypercolumn has three (features.6, .13, .17).
  virtual std::vector<int> feature_blocks() const { return {dim()}; }
};

struct BackboneOptions {
  std::string name = "color";  ///< color | mobilenetv2 | dinov2
  std::string weights;         ///< safetensors file or folder holding model.safetensors
  /// mobilenetv2: -1 = hypercolumn (default), else the output of features[layer].
  /// dinov2: -1 = last layer, else the output of encoder block `layer` (0-based) after the final LayerNorm.
  int layer = -1;
  /// "auto" (bf16 where the CPU has native bf16 arithmetic, AVX512-BF16 or AMX-BF16, else fp32),
  /// "fp32" or "bf16" (emulated, slow, on AVX-512 CPUs without it; fp32 where oneDNN has no bf16
  /// kernels, as on AVX2 CPUs: bf16_available()). The weight-free color backbone is fp32.
  std::string precision = "auto";
};

/// The instruction set oneDNN dispatches to on this CPU, e.g. "avx512_core_amx", "avx512_core_bf16",
/// "avx2" (ONEDNN_MAX_CPU_ISA caps it).
std::string backbone_isa();
/// Whether that instruction set has native bf16 arithmetic (what --precision auto picks bf16 on).
bool native_bf16();
/// Whether oneDNN has bf16 kernels here at all, native or emulated (AVX-512 and up). Where it has
/// none (AVX2 CPUs) a backbone asked for bf16 runs fp32; its precision() says so.
bool bf16_available();
/// The warning a run given --precision `requested` owes its user on this CPU ("" when none): bf16
/// emulated and slow, or not available and run as fp32.
std::string precision_warning(const std::string& requested);

/// Creates a backbone; throws Error(Weights) when weights are missing or do not match.
std::unique_ptr<Backbone> make_backbone(const BackboneOptions& options);

/// Where dinov2 weights are looked for when BackboneOptions::weights is empty; the first existing
/// path wins. Exposed for error messages and docs.
std::vector<std::string> dinov2_weight_candidates();

}  // namespace frontier_seg

#pragma once
#include <string>
#include <vector>

#include "backbones/attention.hpp"
#include "backbones/onednn.hpp"
#include "frontier_seg/backbone.hpp"

namespace frontier_seg {

/// DINOv2 ViT (Hugging Face Dinov2Model / Dinov2WithRegistersModel) on oneDNN matmuls (fp32 or
/// bf16, see Precision) with our fused attention. Size, depth, heads
/// (hidden / 64), register count and the position-embedding grid come from the tensor shapes.
/// extract() returns the patch tokens as a (H/14) x (W/14) grid, the CLS token and the registers,
/// all after the final LayerNorm (or HF hidden_states[layer] when layer >= 0, without it).
/// Pixels right of / below the last full patch are not seen by the model; pooling maps them onto
/// the last patch column / row (FeatureMap::extent is 14 * grid).
class DinoV2 : public Backbone {
 public:
  DinoV2(const std::string& weights_path, int layer, Precision precision = Precision::F32);
  std::string name() const override { return "dinov2"; }
  std::string describe() const override;
  int dim() const override { return D_; }
  int min_input_size() const override { return kPatch; }
  FeatureMap extract(const ImageView& rgb) override;
  bool overlaps_superpixels() const override { return false; }  // ~20x SLICO, scales over cores
  std::string precision() const override { return bf16_ ? "bf16" : "fp32"; }

  static constexpr int kPatch = 14;
  int depth() const { return static_cast<int>(layers_.size()); }
  int registers() const { return R_; }
  /// The forward GEMM FLOPs for an image of h x w patches (for the roofline in bench/).
  double gemm_flops(int gh, int gw) const;

  struct Layer {
    std::vector<float> n1w, n1b, n2w, n2b;
    dnn::Linear qkv, proj, fc1, fc2;  // proj and fc2 add their LayerScale residual into x
  };

 private:
  std::string path_;
  int layer_;
  int D_ = 0, heads_ = 0, R_ = 0, mlp_ = 0, pos_grid_ = 0;
  bool bf16_ = false;
  std::vector<float> cls_, reg_, pos_, lnw_, lnb_;
  dnn::Linear patch_;
  std::vector<Layer> layers_;
  // Activation buffers kept between frames (Backbone::extract runs on one thread at a time).
  // With bf16 the matmul sources (h, att, m) are bf16 copies; the residual stream x stays fp32.
  struct Workspace {
    std::vector<float> x, cols, h, qkv, att, m;
    std::vector<std::uint16_t> cols16, h16, qkv16, att16, m16;
    AttentionWorkspace attention;
    dnn::Attention attention16;
  } ws_;
};

/// PyTorch interpolate(mode="bicubic", align_corners=False, antialias=True) of a row-major
/// in_h x in_w grid of `dim`-vectors to out_h x out_w (separable, Keys a = -0.5, normalised taps).
std::vector<float> resize_bicubic_aa(const float* in, int in_h, int in_w, int dim, int out_h, int out_w);

}  // namespace frontier_seg

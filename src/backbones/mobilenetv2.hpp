#pragma once
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

#include "backbones/onednn.hpp"
#include "frontier_seg/backbone.hpp"

namespace frontier_seg {

/// torchvision mobilenet_v2 (features.0 .. features.18), BatchNorm folded into the convolutions at
/// load, every convolution a oneDNN primitive (ReLU6 and the residual fused as post-ops) with the
/// activations in oneDNN's blocked layouts, fp32 or bf16 (Precision).
class MobileNetV2 : public Backbone {
 public:
  /// layer -1: hypercolumn of features.6 (stride 8), features.13 (16) and features.17 (32), each
  /// L2-normalised per cell, on the stride-8 grid. layer L in [0, 18]: the output of features[L].
  MobileNetV2(const std::string& weights_path, int layer, Precision precision = Precision::F32);
  std::string name() const override { return "mobilenetv2"; }
  std::string describe() const override;
  int dim() const override { return dim_; }
  int min_input_size() const override { return 32; }
  FeatureMap extract(const ImageView& rgb) override;
  std::string precision() const override { return bf16_ ? "bf16" : "fp32"; }
  std::vector<int> feature_blocks() const override;

  struct Conv {
    int cout = 0, cin = 0, k = 1;
    bool depthwise = false, relu6 = true;
    std::vector<float> w;  ///< cout x (cin/groups) x k x k, BatchNorm folded
    std::vector<float> b;  ///< cout
  };
  struct Block {
    std::vector<Conv> convs;
    bool residual = false;
    int stride = 1;  ///< of its 3x3 convolution (1 for the 1x1-only head): output = out_size(input, 3, stride)
  };

 private:
  // The primitives of one input size, built on the first frame of that size.
  struct Net {
    int h = 0, w = 0;
    struct Step {
      bool convert_src = false;        // bf16: the fp32 block input is first converted (reordered)
      dnnl::memory src_f32;
      dnnl::reorder to_src;
      dnnl::primitive conv;
      std::unordered_map<int, dnnl::memory> args;
      dnnl::memory dst;
      bool residual = false;           // dst starts as the block input (sum post-op)
      dnnl::memory residual_src;
      dnnl::reorder copy_residual;
      int readout = -1;                // index into plain: this block output is read out
      dnnl::reorder to_plain;
    };
    dnnl::memory image, input;  // the fp32 CHW image and the stem's source
    dnnl::reorder to_input;
    std::vector<Step> steps;
    std::vector<dnnl::memory> plain;  // fp32 NCHW read-outs (hypercolumn layers or the chosen layer)
    std::vector<dnnl::memory> buffers;  // ping-pong block outputs, the two mid activations, a bf16 input copy
  };
  Net build_net(int h, int w) const;

  std::string path_;
  int layer_;
  bool bf16_ = false;
  int dim_ = 0;
  float mean_[3], std_[3];
  std::vector<Block> blocks_;  // features.0 .. features.18
  std::unique_ptr<Net> net_;   // reused across frames (extract is not reentrant, see Backbone)
};

}  // namespace frontier_seg

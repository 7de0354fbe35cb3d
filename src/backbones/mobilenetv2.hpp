#pragma once
#include <memory>
#include <string>
#include <vector>

#include "frontier_seg/backbone.hpp"

namespace frontier_seg {

/// torchvision mobilenet_v2 (features.0 .. features.18), BatchNorm folded into the convolutions at
/// load, CHW float32 activations, pointwise and stem convolutions through sgemm.
class MobileNetV2 : public Backbone {
 public:
  /// layer -1: hypercolumn of features.6 (stride 8), features.13 (16) and features.17 (32), each
  /// L2-normalised per cell, on the stride-8 grid. layer L in [0, 18]: the output of features[L].
  MobileNetV2(const std::string& weights_path, int layer);
  std::string name() const override { return "mobilenetv2"; }
  std::string describe() const override;
  int dim() const override { return dim_; }
  int min_input_size() const override { return 32; }
  FeatureMap extract(const ImageView& rgb) override;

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
  struct Scratch {  // per thread: expanded rows of a band, one strip's depthwise output, im2col, a zero row
    std::vector<float> expanded, dw, col, zero;
  };
  void run_block(const Block& b, const float* in, int cin, int h, int w, float* out);

  std::string path_;
  int layer_;
  int dim_ = 0;
  float mean_[3], std_[3];
  std::vector<Block> blocks_;  // features.0 .. features.18
  // Reused across frames (extract is not reentrant, see Backbone).
  std::vector<Scratch> scratch_;
  std::vector<float> act_[2], keep_[3];
};

}  // namespace frontier_seg

#pragma once
#include "frontier_seg/backbone.hpp"

namespace frontier_seg {

/// Weight-free colour/texture backbone: on a stride-8 grid, local CIELAB mean and spread, gradient
/// energy, a 6-bin orientation histogram and fine-texture energy over a 16x16 neighbourhood.
/// Fixed scales (no per-frame normalisation) so a colour means the same in every frame.
class ColorBackbone : public Backbone {
 public:
  static constexpr int kStride = 8;
  static constexpr int kDim = 14;
  std::string name() const override { return "color"; }
  std::string describe() const override;
  int dim() const override { return kDim; }
  int min_input_size() const override { return 2 * kStride; }
  FeatureMap extract(const ImageView& rgb) override;
};

}  // namespace frontier_seg

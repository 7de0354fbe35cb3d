#include <string>

#include "frontier_seg/error.hpp"
#include "frontier_seg/params.hpp"

namespace frontier_seg {

PipelineParams preset_params(const std::string& preset, const std::string& backbone) {
  PipelineParams p;
  p.preset = preset;
  DescriptorParams& d = p.descriptors;
  const bool vit = backbone == "dinov2";
  if (preset == "paper") {
    d.l2_normalize = 0;
    d.register_weight = vit ? 0.25f : 0.0f;
    d.cls_weight = vit ? 0.1f : 0.0f;
    p.weight_by_pixels = false;
    p.global_restarts = 0;
  } else if (preset == "default") {
    // Measured with bench/quality.sh (README, "Quality"): pixel-weighted global k-means raised the
    // 7-set mean by ~2.4 points (RUGD +11, YCOR +1.5..2.4, CamVid within the seed spread); L2
    // normalisation of learned features and the 0.1 global-token blend each won with it.
    d.l2_normalize = backbone == "color" ? 0 : 1;
    d.register_weight = vit ? 0.25f : 0.0f;
    d.cls_weight = 0.1f;
    p.weight_by_pixels = true;
    p.global_restarts = 10;
  } else {
    throw Error(ErrorKind::InvalidArgument, "", "unknown --preset '" + preset + "' (paper or default)");
  }
  return p;
}

}  // namespace frontier_seg

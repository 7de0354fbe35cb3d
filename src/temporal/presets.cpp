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
    // The struct defaults, measured with bench/quality.sh (README, "Quality"): pixel-weighted
    // global k-means with 10 restarts raised the 7-set mean by ~2.6 points (RUGD +14, YCOR
    // +1..3, CamVid within the seed spread), 20 restarts by 0.15 more with a smaller seed spread;
    // L2 normalisation of learned features and the 0.1 global-token blend each won with it. Only
    // the resolved values are spelled out here.
    d.l2_normalize = backbone == "color" ? 0 : 1;
    d.register_weight = vit ? 0.25f : 0.0f;
  } else {
    throw Error(ErrorKind::InvalidArgument, "", "unknown --preset '" + preset + "' (paper or default)");
  }
  return p;
}

}  // namespace frontier_seg

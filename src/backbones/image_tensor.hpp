#pragma once
// Shared by the learned backbones: weights-path resolution and image -> normalised CHW float.
#include <string>
#include <vector>

#include "frontier_seg/image.hpp"

namespace frontier_seg {

/// A file, or a folder holding model.safetensors. Throws Error(Weights) with what to download
/// when nothing is there.
std::string resolve_weights_path(const std::string& path, const std::string& backbone, const std::string& hint);

/// RGB/255 normalised per channel: out[c*H*W + y*W + x] = (rgb/255 - mean[c]) / std[c].
std::vector<float> image_to_chw(const ImageView& view, const float mean[3], const float stdev[3]);

}  // namespace frontier_seg

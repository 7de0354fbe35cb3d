#pragma once
/// @file viz.hpp
/// Colours for cluster ids, so every consumer draws the same id in the same colour.
#include <cstdint>
#include <vector>

#include "frontier_seg/image.hpp"

namespace frontier_seg {

/// RGB colour of cluster `id` from the fixed palette (the same in every frame and run).
void cluster_rgb(int id, std::uint8_t rgb[3]);

/// Colourised labels as packed RGB8 (width * height * 3 bytes, row-major, no padding).
std::vector<std::uint8_t> colorize_rgb(const LabelMap& labels);

/// `alpha` blend of an image (same size as the labels) with its colourised labels, as packed RGB8.
std::vector<std::uint8_t> overlay_rgb(const ImageView& image, const LabelMap& labels, float alpha = 0.5f);

/// The distinct cluster ids present in a label map, ascending.
std::vector<std::uint16_t> cluster_ids(const LabelMap& labels);

}  // namespace frontier_seg

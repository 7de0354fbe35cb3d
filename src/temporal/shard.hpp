#pragma once
// How `mpirun -np N segment` splits a sequence: contiguous blocks of frames per rank, each window
// owned by the rank whose block holds its first frame; the frames of a window past its owner's
// block are computed by the next ranks and handed over (run.cpp).
#include <algorithm>
#include <climits>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace frontier_seg {

struct Shard {
  int first_window = 0, end_window = INT_MAX;          // the windows this rank owns
  std::size_t first_frame = 0, end_frame = SIZE_MAX;  // their frames
  std::size_t begin = 0, end = SIZE_MAX;              // the frames this rank decodes and computes
  std::vector<std::size_t> bounds;                     // rank r computes frames [bounds[r], bounds[r + 1])
  std::size_t foreign() const { return std::min(end, first_frame) - begin; }
  /// The rank whose block holds frame i.
  int producer(std::size_t i) const;
};

/// A window's local k-means per frame, as a share of a frame's own work with `backbone`.
double local_clustering_share(const std::string& backbone);

/// Block boundaries (ranks + 1 of them) of equal cost: a rank pays one unit per frame of its block
/// and `share` per frame of the windows (of w frames) that start in it.
std::vector<std::size_t> balanced_bounds(std::size_t total, std::size_t w, int ranks, double share);

/// Rank `rank`'s part of `total` frames in windows of w (1: per-frame).
Shard make_shard(std::size_t total, std::size_t w, int rank, int ranks, double share);

}  // namespace frontier_seg

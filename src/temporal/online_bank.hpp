#pragma once
// The online mode's global model: a bank of at most K centroids whose ids, once emitted, keep
// their meaning, refitted every window to a bounded reservoir of recent merged segments so that it
// follows terrain that appears later in the stream.
#include <cstddef>
#include <cstdint>
#include <deque>
#include <vector>

#include "frontier_seg/online.hpp"

namespace frontier_seg {

class OnlineBank {
 public:
  /// K: most centroids; d: descriptor dimension.
  OnlineBank(int K, std::size_t d, const OnlineParams& params, std::uint64_t seed);
  /// Takes one window's merged segments (m x d descriptors, their pixel counts) into the bank:
  /// they join the reservoir (the oldest windows leave it beyond OnlineParams::reservoir
  /// segments); segments farther from every centroid than the novelty threshold seed new
  /// centroids while fewer than K exist; then a few pixel-weighted Lloyd iterations over the
  /// reservoir, warm-started from the bank, move each centroid to the mean of its recent members
  /// (a centroid without members keeps its place and its id).
  void absorb(std::size_t m, const float* x, const std::uint32_t* pixels);
  /// Each of m segments' nearest centroid: its cluster id.
  std::vector<std::int32_t> label(std::size_t m, const float* x) const;
  int clusters() const { return static_cast<int>(centroids_.size() / d_); }
  /// Bytes held (bank and reservoir): bounded by K and OnlineParams::reservoir.
  std::size_t bytes() const;

 private:
  void refit();
  int K_;
  std::size_t d_;
  OnlineParams p_;
  std::uint64_t seed_;
  std::uint64_t windows_ = 0;
  std::vector<float> centroids_;  // clusters x d
  // Reservoir: whole windows, oldest first.
  struct Window {
    std::vector<float> x;
    std::vector<float> w;
  };
  std::deque<Window> reservoir_;
  std::size_t reservoir_rows_ = 0;
  double threshold_ = 0;  // squared distance beyond which a segment is novel (learned)
};

}  // namespace frontier_seg

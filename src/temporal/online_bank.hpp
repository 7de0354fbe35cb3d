#pragma once
// The online mode's global model: a bank of at most K centroids whose ids, once emitted, keep
// their meaning. Each window's merged segments move the centroids: by a running mean of every
// segment a centroid took in ("mean", the default), or by Lloyd iterations over a bounded reservoir
// of recent segments ("reservoir"); segments far from every centroid open new ones while fewer
// than K exist, and in a full bank once its closest pairs have merged (OnlineParams::merges): at
// most K ids are alive at a time, and a merged-away id is never handed out again.
#include <cstddef>
#include <cstdint>
#include <deque>
#include <vector>

#include "frontier_seg/kmeans.hpp"
#include "frontier_seg/online.hpp"

namespace frontier_seg {

class OnlineBank {
 public:
  /// K: most centroids; d: descriptor dimension.
  OnlineBank(int K, std::size_t d, const OnlineParams& params, std::uint64_t seed);
  /// Takes one window's merged segments (m x d descriptors, their pixel counts) into the bank:
  /// segments farther from every centroid than the novelty threshold seed new centroids while
  /// fewer than K exist; then, "mean": each segment joins its nearest centroid's running mean;
  /// "reservoir": they join the reservoir (the oldest windows leave it beyond
  /// OnlineParams::reservoir segments) and a few pixel-weighted Lloyd iterations over it,
  /// warm-started from the bank, move each centroid to the mean of its recent members. A centroid
  /// without members keeps its place and its id.
  void absorb(std::size_t m, const float* x, const std::uint32_t* pixels);
  /// Each of m segments' nearest centroid: its cluster id.
  std::vector<std::int32_t> label(std::size_t m, const float* x) const;
  int clusters() const { return static_cast<int>(centroids_.size() / d_); }
  /// Ids handed out so far (ids retired by merges included): the largest label + 1.
  int ids_issued() const { return next_id_; }
  /// Bytes held (bank and reservoir): bounded by K and OnlineParams::reservoir.
  std::size_t bytes() const;

 private:
  void refit();
  void add_centroids(const std::vector<float>& c);
  KMeansResult make_room(KMeansResult km, int room, const std::vector<float>& x, const std::vector<float>& w,
                         const std::vector<float>& nd, std::uint64_t seed);
  double cheapest_merge(int& a, int& b) const;
  void merge(int a, int b);
  static double novel_cost(const std::vector<float>& w, const std::vector<float>& dist, const float* to_new);
  static constexpr std::int64_t kMaxIds = 65536;  // ids are written as 16-bit labels
  std::vector<std::int32_t> ids_;                  // each centroid's id
  std::vector<std::uint64_t> born_;                // the window each centroid opened in
  std::int32_t next_id_ = 0;
  void running_mean(const std::vector<float>& x, const std::vector<float>& w);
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
  double threshold_ = 0;       // squared distance beyond which a segment is novel (learned)
  std::vector<double> mass_;  // each centroid's pixels so far (taken in by "mean"), one per centroid
  double spread_sum_ = 0, spread_mass_ = 0;  // "mean": pixel-weighted squared distances to the centroid joined
};

}  // namespace frontier_seg

#pragma once
/// @file online.hpp
/// Streaming segmentation: frames in one by one, final labels out 1 + commit_delay windows later,
/// never relabelled, with memory bounded by those windows plus a bank of at most K global
/// centroids (and, with the "reservoir" update, its bounded reservoir).
#include <cstdint>
#include <memory>
#include <vector>

#include "frontier_seg/backbone.hpp"
#include "frontier_seg/image.hpp"
#include "frontier_seg/params.hpp"
#include "frontier_seg/segmenter.hpp"

namespace frontier_seg {

/// One frame whose labels are final.
struct EmittedFrame {
  std::size_t index = 0;  ///< position in the stream (0-based)
  LabelMap labels;        ///< global cluster ids at the frame's original resolution
};

/// Online segmenter. Per window of params.window frames: the same local stage as offline
/// (superpixels, features, k-means with k_local, merge); then a bank of at most k_global
/// centroids that persists across windows takes the window's merged segments in: segments far
/// from every centroid open new ones by k-means over the novel segments while fewer than k_global
/// exist (in a full bank after its closest pairs merged, retiring ids), and each segment moves its
/// nearest centroid (OnlineParams::update: the running mean of every segment it took in, or Lloyd
/// refits over a bounded reservoir of recent segments; both warm, so every id keeps its cluster);
/// commit_delay windows later the window's segments take
/// their nearest centroid and its frames are emitted, final. Latency: 1 + commit_delay windows.
/// Deterministic for a given seed. Not thread-safe.
class OnlineSegmenter {
 public:
  OnlineSegmenter(const PipelineParams& params, Backbone& backbone, const OnlineParams& online = {},
                  Callbacks callbacks = {});
  ~OnlineSegmenter();
  OnlineSegmenter(const OnlineSegmenter&) = delete;
  OnlineSegmenter& operator=(const OnlineSegmenter&) = delete;

  /// Adds the next frame; returns the frames that became final (a whole window, or nothing).
  std::vector<EmittedFrame> push(const ImageView& image);
  /// Closes the last, partial window and returns the frames still waiting for their labels.
  std::vector<EmittedFrame> flush();
  /// Centroids in the bank now (<= k_global).
  int clusters() const;
  /// Ids handed out so far (> clusters() once merges retired some; OnlineParams::merges).
  int ids_issued() const;
  /// Bytes held by the bank and the current window's buffers (bounded; for monitoring).
  std::size_t state_bytes() const;
  const StageTimes& times() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace frontier_seg

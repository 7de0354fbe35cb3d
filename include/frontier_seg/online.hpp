#pragma once
/// @file online.hpp
/// Streaming segmentation: frames in one by one, final labels out one window later, never
/// relabelled, with memory bounded by one window plus a bank of at most K global centroids.
#include <cstdint>
#include <memory>
#include <vector>

#include "frontier_seg/backbone.hpp"
#include "frontier_seg/image.hpp"
#include "frontier_seg/params.hpp"
#include "frontier_seg/segmenter.hpp"

namespace frontier_seg {

/// How the persistent global model follows the stream.
struct OnlineParams {
  /// Each window's assigned mass is added to a centroid's mass after multiplying the old mass by
  /// this; lower values follow changing terrain faster, higher values keep labels steadier.
  float decay = 0.95f;
  /// A merged segment whose squared distance to its nearest centroid exceeds `novelty` times the
  /// bank's running mean assignment distance starts a new cluster (while fewer than K exist).
  float novelty = 2.5f;
  /// Share of the K centroids the first window may create; the rest stay free for terrain that
  /// appears later (new clusters are never taken from existing ones). 1.0 measured best on CamVid
  /// (46.0 temporal mIoU vs 44.5 at 0.8 with novelty 2.0); lower it for long drives whose terrain
  /// changes.
  float initial_fraction = 1.0f;
};

/// One frame whose labels are final.
struct EmittedFrame {
  std::size_t index = 0;  ///< position in the stream (0-based)
  LabelMap labels;        ///< global cluster ids at the frame's original resolution
};

/// Online segmenter. Per window of params.window frames: the same local stage as offline
/// (superpixels, features, k-means with k_local, merge); then each merged segment is assigned to
/// the nearest centroid of a bank that persists across windows (up to k_global centroids, created
/// from the first window by k-means and grown by k-means over novel segments), the frames are
/// emitted, and the bank is updated with the window's segments (mass-weighted running means
/// with decay). Deterministic for a given seed and thread count. Not thread-safe.
class OnlineSegmenter {
 public:
  OnlineSegmenter(const PipelineParams& params, Backbone& backbone, const OnlineParams& online = {},
                  Callbacks callbacks = {});
  ~OnlineSegmenter();
  OnlineSegmenter(const OnlineSegmenter&) = delete;
  OnlineSegmenter& operator=(const OnlineSegmenter&) = delete;

  /// Adds the next frame; returns the frames that became final (a whole window, or nothing).
  std::vector<EmittedFrame> push(const ImageView& image);
  /// Closes the last, partial window and returns its frames.
  std::vector<EmittedFrame> flush();
  /// Centroids in the bank now (<= k_global).
  int clusters() const;
  /// Bytes held by the bank and the current window's buffers (bounded; for monitoring).
  std::size_t state_bytes() const;
  const StageTimes& times() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace frontier_seg

#pragma once
/// @file metrics.hpp
/// The paper's evaluation protocol: cluster -> class matching, then mIoU, mAcc, pixAcc,
/// over/under-segmentation entropies and temporal flicker. Ground truth is used for scoring only.
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace frontier_seg {

enum class Matching {
  Majority,   ///< many-to-one: each cluster takes the class it overlaps most (ties -> lowest id)
  Hungarian,  ///< one-to-one, maximising total overlap; unmatched clusters count as wrong
};

struct ClassScore {
  std::string name;
  double iou = 0;            ///< percent; NaN-free: 0 for classes absent from gt and predictions
  double acc = 0;            ///< percent
  std::uint64_t pixels = 0;  ///< ground-truth pixels of the class
};

/// Scores of one protocol (temporal or zero-shot). Percentages for mIoU/mAcc/pixAcc, nats for
/// the entropies.
struct MetricsBlock {
  double mIoU = 0, mAcc = 0, pixAcc = 0;
  double OSE = 0, USE = 0;            ///< H(pred|gt), H(gt|pred)
  double OSE_norm = 0, USE_norm = 0;  ///< OSE / log K, USE / log C (0 when K or C is 1)
  double flicker = 0;                 ///< fraction of gt-stable pixels whose mapped label changes
  std::vector<ClassScore> per_class;  ///< one per class name, in class-id order
  /// confusion[g * C + p]: pixels of gt class g mapped to class p; a last column (index C) holds
  /// pixels of clusters left unmatched by Hungarian matching. Size C * (C + 1).
  std::vector<std::uint64_t> confusion;
};

/// Streams frames once and computes both protocols.
/// Memory: O(K*C) tables, one K*K transition table and the previous frame's labels.
class Evaluator {
 public:
  explicit Evaluator(std::vector<std::string> class_names, Matching matching = Matching::Majority);
  /// Adds one frame of n pixels. pred: cluster ids; gt: class ids in [0, C) or -1 for void.
  /// Consecutive frames of equal n are compared for flicker.
  void add_frame(std::size_t n, const std::uint16_t* pred, const std::int32_t* gt);
  std::size_t frames() const { return frames_; }
  /// One mapping for the whole sequence.
  MetricsBlock temporal() const;
  /// One mapping per frame.
  MetricsBlock zeroshot() const;
  const std::vector<std::string>& class_names() const { return names_; }
  /// Temporal mapping cluster id -> class id (-1 unmatched), for visualisation.
  std::vector<int> temporal_mapping() const;

 private:
  std::vector<std::string> names_;
  Matching matching_;
  std::size_t frames_ = 0;
  int k_ = 0;  // 1 + largest cluster id seen
  std::vector<std::uint64_t> joint_;       // k_ x C over the sequence
  std::vector<std::uint64_t> transitions_; // k_ x k_: (prev cluster, cur cluster) where gt is stable
  std::uint64_t stable_pixels_ = 0;
  // zero-shot accumulators
  std::vector<std::uint64_t> zs_confusion_;
  double zs_ose_sum_ = 0, zs_use_sum_ = 0, zs_norm_k_ = 0;
  std::uint64_t zs_pixels_ = 0, zs_flicker_changed_ = 0;
  std::vector<int> prev_zs_map_;
  std::vector<std::uint16_t> prev_pred_;
  std::vector<std::int32_t> prev_gt_;

  void grow(int k);
};

/// Cluster -> class mapping from a k x c overlap table (row-major). -1 for clusters left unmatched.
std::vector<int> match_clusters(int k, int c, const std::uint64_t* overlap, Matching matching);

}  // namespace frontier_seg

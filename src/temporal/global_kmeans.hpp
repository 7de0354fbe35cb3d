#pragma once
// The global stage's k-means over the merged segments of every window, on one rank or many.
// Seeding and assignments are kmeans()'s (the same sample, the same k-means++, the same per-point
// distances); centroid sums, masses and the inertia are exact fixed-point integers summed over
// ranks, so the result does not depend on how the windows are split over ranks. No rank holds
// more than its own segments, its equal share of the job's (the rows move to equal shares when
// the ranks' differ), the seeding sample and O(K x D).
#include <cstdint>
#include <vector>

#include "frontier_seg/params.hpp"
#include "temporal/comm.hpp"

namespace frontier_seg {

struct GlobalKMeans {
  int k = 0;
  bool k_capped = false;
  std::size_t n = 0;                 ///< segments over all ranks
  std::vector<float> centroids;      ///< k x d
  std::vector<std::int32_t> labels;  ///< this rank's segments
  double inertia = 0;
  int iterations = 0;
  std::uint64_t bytes_per_iteration = 0;  ///< sent by this rank per Lloyd iteration
};

/// sums[l * d + j] += w_i * round(x_ij * scale) over the points i with labels[i] = l (w null: 1),
/// exactly, in 128-bit integers. max_abs >= every |x_ij|, max_abs * scale < 2^61; max_w >= every
/// w_i. The same integers whatever the thread count or the order of the points.
void add_fixed_point_sums(std::size_t n, std::size_t d, const float* x, const std::uint32_t* w, const std::int32_t* labels,
                          int k, double scale, double max_abs, double max_w, Int128* sums);

/// `x`: this rank's n_local segments (rank order = global order), `w`: their pixel counts (null:
/// unweighted; the ranks agree on it inside — a rank without segments may pass null either way).
/// Collective: every rank calls it.
GlobalKMeans global_kmeans(Comm& comm, std::size_t n_local, std::size_t d, const float* x, const std::uint32_t* w,
                           const KMeansParams& p);

}  // namespace frontier_seg

#pragma once
/// @file kmeans.hpp
/// k-means with k-means++ seeding and restarts, on BLAS.
#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "frontier_seg/params.hpp"

namespace frontier_seg {

struct KMeansResult {
  int k = 0;                      ///< clusters actually used (<= requested, <= n)
  std::size_t d = 0;
  std::vector<float> centroids;   ///< k x d, row-major
  std::vector<std::int32_t> labels;  ///< n, each in [0, k)
  double inertia = 0;             ///< sum of squared distances to the assigned centroid
  int iterations = 0;             ///< Lloyd iterations of the winning restart
  bool k_capped = false;          ///< true when k was reduced to n
};

/// Clusters n points of dimension d (`x`: n x d row-major floats).
/// Deterministic for a given params.seed, whatever the thread count (every block of work runs on one
/// thread with its sums in a fixed order). Turns OpenMP's dynamic teams off for the calling
/// thread (omp_set_dynamic(0)): its oneDNN products need the team they were planned for. Throws Error(InvalidArgument) for
/// n == 0, d == 0, k <= 0 or a negative / non-finite weight.
/// `weights` (n entries, may be null): point i counts weights[i] times in the seeding, the centroid
/// means and the inertia (the pipeline weights a merged segment by its pixel count).
KMeansResult kmeans(std::size_t n, std::size_t d, const float* x, const KMeansParams& params,
                    const float* weights = nullptr);

/// Assigns each of n points to its nearest of k centroids; returns squared distances in `dist`
/// when non-null. `labels` must hold n entries.
void assign_nearest(std::size_t n, std::size_t d, const float* x, int k, const float* centroids,
                    std::int32_t* labels, float* dist);

}  // namespace frontier_seg

#pragma once
// The pieces of kmeans() that the distributed global stage (temporal/global_kmeans) runs too, so
// that its seeding and assignments are those of kmeans() bit for bit.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <random>
#include <vector>

namespace frontier_seg::km {

double uniform01(std::mt19937_64& rng);
/// How many points k-means++ seeds on: max(4096, 30 k), or all n when fewer. The distributed
/// global stage must draw the same sample as kmeans() to give its labels.
inline std::size_t seeding_sample(std::size_t n, std::size_t k) { return n < 4096 || n < 30 * k ? n : (30 * k > 4096 ? 30 * k : 4096); }
void row_norms(std::size_t n, std::size_t d, const float* x, float* out);
/// The same in double (the inertia's sums of squared norms).
void row_norms_double(std::size_t n, std::size_t d, const float* x, double* out);
/// dist[i * m + j] = x_i . c_j for rows points and a few centres m (k-means++ candidates): the
/// AVX-512 blocked kernel where the CPU has it and d % 16 == 0 (every learned backbone's D), else
/// small_dots_reference; both give the same bits.
void small_dots(std::size_t rows, std::size_t d, const float* x, std::size_t m, const float* c, float* dist);
void small_dots_reference(std::size_t rows, std::size_t d, const float* x, std::size_t m, const float* c, float* dist);
/// Whether small_dots() runs the blocked AVX-512 kernel (small_dots_avx512) on this CPU, for d % 16 == 0.
bool small_dots_blocked();
/// The blocked kernel itself: AVX-512 only, and d % 16 == 0.
void small_dots_avx512(std::size_t rows, std::size_t d, const float* x, std::size_t m, const float* c, float* dist);
/// Squared distances dist[i * m + j] of n points to m <= 16 centres (norms xn, cn). A row's
/// result depends only on that row and the centres.
void few_distances(std::size_t n, std::size_t d, const float* x, const float* xn, std::size_t m, const float* c, const float* cn,
                   float* dist);
/// few_distances() for several restarts' candidates at once (restart r: m[r] centres c[r], their
/// norms cn[r], into dist[r]): each block of points read once for all; the same bits as one call each.
void few_distances_many(std::size_t n, std::size_t d, const float* x, const float* xn, std::size_t runs, const std::size_t* m,
                        const float* const* c, const float* const* cn, float* const* dist);
/// Candidates per new centre of greedy k-means++: `requested`, or 2 + ln k (scikit-learn's) for 0;
/// throws Error(InvalidArgument) outside 0..kMaxSeedingTrials.
int seeding_trials(int requested, int k);
/// Greedy k-means++ on n points (weights w may be null), `trials` candidates per new centre.
void seed_kmeanspp(std::size_t n, std::size_t d, const float* x, const float* xn, const float* w, int k, int trials,
                   std::mt19937_64& rng, float* centroids);
/// seed_kmeanspp() (few_distances) for `runs` restarts over the same points, rngs[r] and
/// centroids[r] each restart's: the same centres as one call each, with one pass over the points
/// per step for all of them.
void seed_kmeanspp_many(std::size_t n, std::size_t d, const float* x, const float* xn, const float* w, int k, int trials,
                        std::size_t runs, std::mt19937_64* rngs, float* const* centroids);
/// Every restart's k-means++ seeds (restart r from run_seed[r], into seeds + r k d) on all n
/// points: the restarts in lockstep (seed_kmeanspp_many), a contiguous group of them per thread.
/// The seeds of one seed_kmeanspp() call each, whatever the thread count. Where the sample is every
/// point (a short sequence's global stage: 20 restarts over the same ~2000 segments; an online
/// window's local stage), each restart read them from memory once per centre on its own: 20
/// restarts, n 1800, d 448, K 50, weighted: 69 -> 48 ms on 2 threads, 124 -> 88 ms on 1 (the rest
/// is each restart's serial potentials, in double and in order: their bits pick the centres);
/// the 40-frame MobileNetV2 command 1.875 -> 1.812 s (8 alternating pairs).
void seed_side_by_side(std::size_t n, std::size_t d, const float* x, const float* xn, const float* w, int k, int trials,
                       const std::vector<std::uint64_t>& run_seed, float* seeds);
/// Nearest centre of every point (labels, squared distance mind); returns the (weighted) inertia.
/// A point's result depends only on it and the centres, not on the other points or the threads.
double assign(std::size_t n, std::size_t d, const float* x, const float* xn, const float* w, int k, const float* c,
              std::int32_t* labels, float* mind);

/// Elkan's bounds for Lloyd's assignments of n points x (norms xn) to k centres, kept between
/// iterations: an upper bound on each point's distance to its own centre, a lower bound to every
/// other, both on true distances and widened by the rounding of the computed ones. Without
/// `use_bounds` every assignment is a full one. A point's result depends only on it, the centres
/// and the sequence of full / bounded assignments, not on the other points or the threads.
class ElkanAssign {
 public:
  ElkanAssign(std::size_t n, std::size_t d, std::size_t k, const float* x, const float* xn, bool use_bounds);
  /// The default choice: the n k bounds where they take no more than the points (k <= d).
  static bool worth_bounds(std::size_t n, std::size_t d, std::size_t k);
  /// Every point against every centre c: labels, squared distances mind; the bounds set. Returns
  /// the inertia (weights w may be null) summed as assign() does.
  double full(const float* c, const float* w, std::int32_t* labels, float* mind);
  /// The centres moved from old to c: the labels of the points nearer to another centre now, by
  /// the bounds, or by a full assignment where `full` (or without bounds). Returns the distances
  /// the bounds left to compute (0 for a full one).
  std::size_t reassign(const float* old, const float* c, std::int32_t* labels, bool full);
  /// Every point's squared distance to its own centre in c.
  void own_distances(const float* c, const std::int32_t* labels, float* mind) const;
  /// Point i was moved to another centre by hand: its bounds no longer hold.
  void forget(std::size_t i);

 private:
  std::size_t n_, d_, k_;
  const float* x_;
  const float* xn_;
  std::vector<float> cn_, shift_, half_dist_, upper_, lower_, mind_;
};

/// When the bounds stop paying (points near many centres: on uniform noise every point is), the
/// next assignments are full ones — 1, 2, 4, ... of them after each bounded one that computed
/// more than n k / 8 distances — so the worst case stays near the full assignments' cost.
class BoundsBackoff {
 public:
  /// Whether the next assignment is to be a full one.
  bool full_next() const { return wait_ > 0; }
  /// After an assignment: whether it was full, and the distances a bounded one computed.
  void after(bool was_full, std::size_t computed, std::size_t n, std::size_t k) {
    if (was_full) {
      if (wait_ > 0) --wait_;
      return;
    }
    if (computed * 8 > n * k) {
      wait_ = backoff_;
      backoff_ = std::min(backoff_ * 2, 1 << 20);
    } else {
      backoff_ = 1;
    }
  }

 private:
  int wait_ = 0, backoff_ = 1;
};

/// One restart's Lloyd iterations from the centres in c (k x d; on return the centres of the last
/// assignment, labels its labels), stopping when no label changes, the relative inertia change
/// falls below tol or after max_iter updates.
struct LloydRun {
  double inertia;  ///< of the returned labels to the returned centres
  int iterations;
};
/// With Elkan's bounds (lloyd.cpp, where ElkanAssign::worth_bounds and use_bounds): a point is
/// compared only with the centres its bounds cannot rule out. A point's result does not depend
/// on the thread count.
LloydRun lloyd(std::size_t n, std::size_t d, const float* x, const float* xn, const float* w, int k, int max_iter,
               double tol, float* c, std::int32_t* labels, bool use_bounds = true);
/// Every point compared with every centre in every iteration: what lloyd() is tested against.
LloydRun lloyd_reference(std::size_t n, std::size_t d, const float* x, const float* xn, const float* w, int k, int max_iter,
                         double tol, float* c, std::int32_t* labels);

}  // namespace frontier_seg::km

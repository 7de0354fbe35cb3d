#pragma once
// The pieces of kmeans() that the distributed global stage (temporal/global_kmeans) runs too, so
// that its seeding and assignments are those of kmeans() bit for bit.
#include <cstddef>
#include <cstdint>
#include <functional>
#include <random>
#include <vector>

namespace frontier_seg::km {

double uniform01(std::mt19937_64& rng);
/// How many points k-means++ seeds on: max(4096, 30 k), or all n when fewer. The distributed
/// global stage must draw the same sample as kmeans() to give its labels.
inline std::size_t seeding_sample(std::size_t n, std::size_t k) { return n < 4096 || n < 30 * k ? n : (30 * k > 4096 ? 30 * k : 4096); }
void row_norms(std::size_t n, std::size_t d, const float* x, float* out);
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
/// Computes few_distances() of all n seeding points to m centres (c, their norms cn) into dist.
using DistanceFn = std::function<void(std::size_t m, const float* c, const float* cn, float* dist)>;
/// Greedy k-means++ on n points (weights w may be null). `distances`: how the points' distances
/// to the candidates are computed (null: few_distances here).
void seed_kmeanspp(std::size_t n, std::size_t d, const float* x, const float* xn, const float* w, int k, std::mt19937_64& rng,
                   float* centroids, const DistanceFn* distances = nullptr);
/// Nearest centre of every point (labels, squared distance mind); returns the (weighted) inertia.
/// A point's result depends only on it and the centres, not on the other points or the threads.
double assign(std::size_t n, std::size_t d, const float* x, const float* xn, const float* w, int k, const float* c,
              std::int32_t* labels, float* mind);

/// Elkan's bounds for Lloyd's assignments of n points x (norms xn) to k centres, kept between
/// iterations: an upper bound on each point's distance to its own centre, a lower bound to every
/// other, both on true distances and widened by the rounding of the computed ones (every
/// assignment a full one where the n k bounds would take more than max_bounds floats; by default
/// more than the points themselves and 64 MB). A
/// point's result depends only on it and the centres, not on the other points or the threads.
class ElkanAssign {
 public:
  ElkanAssign(std::size_t n, std::size_t d, std::size_t k, const float* x, const float* xn,
              std::size_t max_bounds = kAuto);
  static constexpr std::size_t kAuto = ~std::size_t{0};
  /// Every point against every centre c: labels, squared distances mind; the bounds set. Returns
  /// the inertia (weights w may be null) summed as assign() does.
  double full(const float* c, const float* w, std::int32_t* labels, float* mind);
  /// The centres moved from old to c: the labels of the points nearer to another centre now.
  void reassign(const float* old, const float* c, std::int32_t* labels);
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

/// One restart's Lloyd iterations from the centres in c (k x d; on return the centres of the last
/// assignment, labels its labels), stopping when no label changes, the relative inertia change
/// falls below tol or after max_iter updates.
struct LloydRun {
  double inertia;  ///< of the returned labels to the returned centres
  int iterations;
};
/// With Elkan's bounds (lloyd.cpp): a point is compared only with the centres its bounds cannot
/// rule out (lloyd_reference where the n k bounds would outweigh the points). A point's result
/// does not depend on the thread count.
LloydRun lloyd(std::size_t n, std::size_t d, const float* x, const float* xn, const float* w, int k, int max_iter,
               double tol, float* c, std::int32_t* labels, std::size_t max_bounds = ElkanAssign::kAuto);
/// Every point compared with every centre in every iteration: what lloyd() is tested against.
LloydRun lloyd_reference(std::size_t n, std::size_t d, const float* x, const float* xn, const float* w, int k, int max_iter,
                         double tol, float* c, std::int32_t* labels);

}  // namespace frontier_seg::km

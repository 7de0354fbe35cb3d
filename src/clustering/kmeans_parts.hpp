#pragma once
// The pieces of kmeans() that the distributed global stage (temporal/global_kmeans) runs too, so
// that its seeding and assignments are those of kmeans() bit for bit.
#include <cstddef>
#include <cstdint>
#include <functional>
#include <random>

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

}  // namespace frontier_seg::km

// Lloyd's iterations with Elkan's bounds (upper to the own centre, lower to every other, both on
// true distances and widened by the rounding of the computed ones): a point is compared only with
// the centres its bounds cannot rule out, and the sums move with the points that change cluster.
// On a 40-frame CamVid window (n 10888, d 448, K 100, 83 iterations over 3 restarts) the full
// assignments took 0.31 s and the centroid updates 0.09 s, while from the fourth iteration on
// fewer than 5 % of the points changed cluster; with the bounds, 0.9 distance per point and
// iteration instead of 100 (and one to the own centre on half of them), 0.19 s in all. The
// distances the bounds leave are not few: high-dimensional centres sit at similar distances, so
// the own centre's distance is recomputed for ~55 % of the points. The labels are the full
// assignments' but at near ties (two centres within rounding: the dots here sum in another order
// than the matrix products), about one point in 27000 per iteration on CamVid 0016E5.
#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <omp.h>

#include "clustering/block_products.hpp"
#include "clustering/kmeans_parts.hpp"
#include "common/simd_clones.hpp"

namespace frontier_seg::km {

namespace {

// Bound on the rounding error of a squared distance computed as |x|^2 + |c|^2 - 2 x.c in fp32
// over d <= ~2000 terms, relative to |x|^2 + |c|^2: the worst case d * 2^-24 of the dot product
// and of each norm, twice over. The bounds below are widened by it, so a point is settled only
// when its true distances prove it; a near tie is recomputed.
inline double rel_err(std::size_t d) { return (2.0 * static_cast<double>(d) + 16.0) * 0x1p-24; }
// Each bound's update rounds once: widen it by a few ulps.
constexpr float kGrow = 1.0f + 4.0f * std::numeric_limits<float>::epsilon();
constexpr float kShrink = 1.0f - 4.0f * std::numeric_limits<float>::epsilon();

// Per-cluster sums in double: the weighted sum of members, of their squared norms, the mass and the
// count. Kept up to date point by point as points move (in point order), so the centroid update
// and the inertia cost O(K d), not a pass over x.
struct Sums {
  Sums(std::size_t k, std::size_t dim) : d(dim), s(k * dim, 0.0), q(k, 0.0), m(k, 0.0), count(k, 0) {}
  void add(std::size_t l, const float* r, double rn, double w, double sign) {
    double* sl = s.data() + l * d;
    const double a = sign * w;
    for (std::size_t j = 0; j < d; ++j) sl[j] += a * r[j];
    q[l] += a * rn;
    m[l] += a;
    count[l] += sign > 0 ? 1 : -1;
  }
  std::size_t d;
  std::vector<double> s, q, m;
  std::vector<long long> count;
};

// One dot product in 4 x 16 float lanes (cloned for AVX2 / AVX-512): four independent chains of
// fused multiply-adds instead of small_dots()'s one, whose latency bound these single products
// (its order, needed for the k-means++ bits, does not matter here: the bounds allow for any).
FS_CLONES_AVX512_AVX2 float dot(std::size_t d, const float* a, const float* b) {
  constexpr std::size_t L = 64;
  float acc[L] = {};
  std::size_t j = 0;
  for (; j + L <= d; j += L)
    for (std::size_t l = 0; l < L; ++l) acc[l] += a[j + l] * b[j + l];
  for (std::size_t h = L / 2; h >= 1; h /= 2)  // a tree, not 64 dependent scalar adds
    for (std::size_t l = 0; l < h; ++l) acc[l] += acc[l + h];
  float s = acc[0];
  for (; j < d; ++j) s += a[j] * b[j];
  return s;
}

// Squared distance of point i to centre l, as the products would give it up to rel_err(d).
inline float own_distance(std::size_t d, const float* xi, float xni, const float* cl, float cnl) {
  return std::max(0.0f, xni + cnl - 2.0f * dot(d, xi, cl));
}

// |a - b|^2 in 16 float lanes (cloned for AVX2 / AVX-512): the centres' shifts and gaps each
// iteration (K^2 d / 2 of them) in double took as long as the assignment itself.
FS_CLONES_AVX512_AVX2 float dist2(std::size_t d, const float* a, const float* b) {
  constexpr std::size_t L = 16;
  float acc[L] = {};
  std::size_t j = 0;
  for (; j + L <= d; j += L)
    for (std::size_t l = 0; l < L; ++l) {
      const float t = a[j + l] - b[j + l];
      acc[l] += t * t;
    }
  float s = 0;
  for (; j < d; ++j) s += (a[j] - b[j]) * (a[j] - b[j]);
  for (std::size_t l = 0; l < L; ++l) s += acc[l];
  return s;
}
// A float sum of d squares is within (d + 1) 2^-24 of the true one, relative: the gaps are shrunk
// and the shifts grown by twice that.
inline float sum_slack(std::size_t d) { return static_cast<float>((2.0 * static_cast<double>(d) + 8.0) * 0x1p-24); }

// Lowers a point's bounds to the centres by their shifts (lo[j] -= shift[j]) and returns the
// smallest, over the centres j, of max(lo[j], half the gap from its own centre to j): its own
// centre is nearest while the upper bound stays below that. hd's own entry is +inf.
FS_CLONES_AVX512_AVX2 float lower_and_settle(std::size_t k, float* lo,
                                                                                    const float* shift,
                                                                                    const float* hd) {
  constexpr std::size_t L = 16;
  float m[L];
  for (float& v : m) v = std::numeric_limits<float>::infinity();
  std::size_t j = 0;
  for (; j + L <= k; j += L)
    for (std::size_t l = 0; l < L; ++l) {
      const float v = (lo[j + l] - shift[j + l]) * kShrink;
      lo[j + l] = v;
      const float t = v > hd[j + l] ? v : hd[j + l];
      m[l] = t < m[l] ? t : m[l];
    }
  float r = std::numeric_limits<float>::infinity();
  for (; j < k; ++j) {
    const float v = (lo[j] - shift[j]) * kShrink;
    lo[j] = v;
    r = std::min(r, std::max(v, hd[j]));
  }
  for (std::size_t l = 0; l < L; ++l) r = std::min(r, m[l]);
  return r;
}

}  // namespace

// 8 double lanes (cloned for AVX2 / AVX-512), rows side by side on the threads.
FS_CLONES_AVX512_AVX2 static double sum_squares(std::size_t d, const float* r) {
  constexpr std::size_t L = 8;
  double acc[L] = {};
  std::size_t j = 0;
  for (; j + L <= d; j += L)
    for (std::size_t l = 0; l < L; ++l) acc[l] += static_cast<double>(r[j + l]) * r[j + l];
  double s = 0;
  for (; j < d; ++j) s += static_cast<double>(r[j]) * r[j];
  for (std::size_t l = 0; l < L; ++l) s += acc[l];
  return s;
}

void row_norms_double(std::size_t n, std::size_t d, const float* x, double* out) {
#pragma omp parallel for schedule(static) if (n * d >= (std::size_t{1} << 20))
  for (long long i = 0; i < static_cast<long long>(n); ++i) out[i] = sum_squares(d, x + static_cast<std::size_t>(i) * d);
}

// As assign(), setting every point's bounds from its row.
double ElkanAssign::full(const float* c, const float* w, std::int32_t* labels, float* mind) {
  row_norms(k_, d_, c, cn_.data());
  if (lower_.empty()) return assign_rows(n_, d_, x_, xn_, w, k_, c, cn_.data(), labels, mind, [](std::size_t, const float*) {});
  const double cmax = *std::max_element(cn_.begin(), cn_.end()), rel = rel_err(d_);
  return assign_rows(n_, d_, x_, xn_, w, k_, c, cn_.data(), labels, mind, [&](std::size_t i, const float* r) {
    const double e = rel * (static_cast<double>(xn_[i]) + cmax);
    upper_[i] = static_cast<float>(std::sqrt(r[labels[i]] + e)) * kGrow;
    float* lo = lower_.data() + i * k_;
    for (std::size_t j = 0; j < k_; ++j) lo[j] = static_cast<float>(std::sqrt(std::max(0.0, r[j] - e))) * kShrink;
  });
}

ElkanAssign::ElkanAssign(std::size_t n, std::size_t d, std::size_t k, const float* x, const float* xn, bool use_bounds)
    : n_(n), d_(d), k_(k), x_(x), xn_(xn), cn_(k) {
  if (!use_bounds) return;
  shift_.resize(k);
  half_dist_.resize(k * k);
  upper_.resize(n);
  lower_.resize(n * k);
}

// No more bounds than the points take: with the colour backbone's 14 dimensions and K 100 they were
// 7x the descriptors (peak RSS of a 1000-frame run 51 -> 87 MiB), for a k-means that is cheap anyway.
bool ElkanAssign::worth_bounds(std::size_t, std::size_t d, std::size_t k) { return k <= d; }

void ElkanAssign::own_distances(const float* c, const std::int32_t* labels, float* mind) const {
  std::vector<float> cn(k_);
  row_norms(k_, d_, c, cn.data());
#pragma omp parallel for schedule(static)
  for (long long ii = 0; ii < static_cast<long long>(n_); ++ii) {
    const std::size_t i = static_cast<std::size_t>(ii), l = static_cast<std::size_t>(labels[i]);
    mind[i] = own_distance(d_, x_ + i * d_, xn_[i], c + l * d_, cn[l]);
  }
}

std::size_t ElkanAssign::reassign(const float* old, const float* c, std::int32_t* labels, bool full_assignment) {
  if (full_assignment || lower_.empty()) {
    mind_.resize(n_);  // scratch for the distances, only where a full assignment runs
    full(c, nullptr, labels, mind_.data());
    return 0;
  }
  const std::size_t d = d_, k = k_;
  row_norms(k, d, c, cn_.data());
  const double cmax = *std::max_element(cn_.begin(), cn_.end());
  for (std::size_t l = 0; l < k; ++l)
    shift_[l] = std::sqrt(dist2(d, c + l * d, old + l * d) * (1.0f + sum_slack(d))) * kGrow;
  // Half the distances between centres: a point nearer to its own centre than half the way to
  // centre j is nearer to it than to j.
  for (std::size_t l = 0; l < k; ++l) {
    half_dist_[l * k + l] = std::numeric_limits<float>::infinity();
    for (std::size_t o = l + 1; o < k; ++o)
      half_dist_[l * k + o] = half_dist_[o * k + l] = 0.5f * std::sqrt(dist2(d, c + l * d, c + o * d) * (1.0f - sum_slack(d))) * kShrink;
  }
  const float* cn = cn_.data();
  const float* shift = shift_.data();
  const float* half_dist = half_dist_.data();
  std::size_t computed = 0;
#pragma omp parallel for schedule(dynamic, 256) reduction(+ : computed)
  for (long long ii = 0; ii < static_cast<long long>(n_); ++ii) {
    const std::size_t i = static_cast<std::size_t>(ii);
    const float* xi = x_ + i * d;
    const float ei = static_cast<float>(rel_err(d) * (xn_[i] + cmax));
    float* lo = lower_.data() + i * k;
    std::size_t a = static_cast<std::size_t>(labels[i]);
    const float settle = lower_and_settle(k, lo, shift, half_dist + a * k);
    float u = (upper_[i] + shift[a]) * kGrow;
    if (u <= settle) {
      upper_[i] = u;
      continue;
    }
    // The bound has grown past the others': the distance itself, then the centres it cannot rule out.
    float ra = own_distance(d, xi, xn_[i], c + a * d, cn[a]);
    ++computed;
    u = std::sqrt(ra + ei) * kGrow;
    if (u <= settle) {
      upper_[i] = u;
      continue;
    }
    for (std::size_t j = 0; j < k; ++j) {
      if (j == a || u <= lo[j] || u <= half_dist[a * k + j]) continue;
      const float rj = own_distance(d, xi, xn_[i], c + j * d, cn[j]);
      ++computed;
      lo[j] = std::sqrt(std::max(0.0f, rj - ei)) * kShrink;
      if (rj < ra) {
        lo[a] = std::sqrt(std::max(0.0f, ra - ei)) * kShrink;
        a = j;
        ra = rj;
        u = std::sqrt(ra + ei) * kGrow;
      }
    }
    upper_[i] = u;
    labels[i] = static_cast<std::int32_t>(a);
  }
  return computed;
}

void ElkanAssign::forget(std::size_t i) {
  if (!upper_.empty()) upper_[i] = std::numeric_limits<float>::infinity();
}

LloydRun lloyd(std::size_t n, std::size_t d, const float* x, const float* xn, const float* w, int k_, int max_iter,
               double tol, float* c, std::int32_t* labels, bool use_bounds) {
  const std::size_t k = static_cast<std::size_t>(k_);
  ElkanAssign bounds(n, d, k, x, xn, use_bounds && ElkanAssign::worth_bounds(n, d, k));
  BoundsBackoff backoff;
  std::vector<float> mind(n), old(k * d);
  double inertia = bounds.full(c, w, labels, mind.data());
  auto wt = [w](std::size_t i) { return w ? static_cast<double>(w[i]) : 1.0; };
  // The squared norms in double for the sums' Q: the inertia is a difference of such sums.
  std::vector<double> xq(n);
  row_norms_double(n, d, x, xq.data());
  Sums sums(k, d);
  for (std::size_t i = 0; i < n; ++i) sums.add(static_cast<std::size_t>(labels[i]), x + i * d, xq[i], wt(i), 1.0);
  std::vector<std::int32_t> prev;
  int it = 0;
  for (; it < max_iter; ++it) {
    std::copy(c, c + k * d, old.begin());
    bool reseeded = false;
    // An empty cluster takes the point farthest from its centre (each such point used once), as
    // kmeans() always did; that needs every point's distance, which the bounds do not keep.
    if (std::find(sums.count.begin(), sums.count.end(), 0) != sums.count.end()) {
      bounds.own_distances(c, labels, mind.data());
      for (std::size_t l = 0; l < k; ++l) {
        if (sums.count[l] > 0) continue;
        std::size_t far = 0;
        for (std::size_t i = 1; i < n; ++i)
          if (mind[i] > mind[far]) far = i;
        const std::size_t from = static_cast<std::size_t>(labels[far]);
        sums.add(from, x + far * d, xq[far], wt(far), -1.0);
        sums.add(l, x + far * d, xq[far], wt(far), 1.0);
        labels[far] = static_cast<std::int32_t>(l);
        mind[far] = 0;
        bounds.forget(far);
        reseeded = true;
      }
    }
    for (std::size_t l = 0; l < k; ++l) {
      if (sums.count[l] == 0 || !(sums.m[l] > 0)) continue;  // the donor emptied by re-seeding keeps its old centre
      const double* s = sums.s.data() + l * d;
      for (std::size_t j = 0; j < d; ++j) c[l * d + j] = static_cast<float>(s[j] / sums.m[l]);
    }
    prev.assign(labels, labels + n);
    const bool full = backoff.full_next();
    backoff.after(full, bounds.reassign(old.data(), c, labels, full), n, k);
    std::size_t moved = 0;
    for (std::size_t i = 0; i < n; ++i) {
      if (labels[i] == prev[i]) continue;
      ++moved;
      sums.add(static_cast<std::size_t>(prev[i]), x + i * d, xq[i], wt(i), -1.0);
      sums.add(static_cast<std::size_t>(labels[i]), x + i * d, xq[i], wt(i), 1.0);
    }
    // The inertia of the new labels to the current centres, from the sums: sum over clusters of
    // Q - 2 c.S + M |c|^2.
    double next = 0;
    for (std::size_t l = 0; l < k; ++l) {
      const double* s = sums.s.data() + l * d;
      const float* cl = c + l * d;
      double cs = 0, cc = 0;
      for (std::size_t j = 0; j < d; ++j) {
        cs += cl[j] * s[j];
        cc += static_cast<double>(cl[j]) * cl[j];
      }
      next += sums.q[l] - 2.0 * cs + sums.m[l] * cc;
    }
    next = std::max(0.0, next);
    const double change = std::abs(inertia - next) / std::max(next, 1e-30);
    inertia = next;
    if ((moved == 0 && !reseeded) || change < tol) {
      ++it;
      break;
    }
  }
  return {inertia, it};
}

}  // namespace frontier_seg::km

#include "frontier_seg/kmeans.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include <omp.h>

#include "backbones/onednn.hpp"
#include "clustering/block_products.hpp"
#include "clustering/kmeans_parts.hpp"
#include "common/threads.hpp"
#include "frontier_seg/error.hpp"

namespace frontier_seg {

namespace km {

double uniform01(std::mt19937_64& rng) {
  return static_cast<double>(rng() >> 11) * (1.0 / 9007199254740992.0);
}

void row_norms(std::size_t n, std::size_t d, const float* x, float* out) {
  // A few centres' norms (every assignment) are not worth a fork: see kmeans() on barriers.
#pragma omp parallel for schedule(static) if (n * d >= (std::size_t{1} << 20))
  for (long long i = 0; i < static_cast<long long>(n); ++i) {
    const float* r = x + static_cast<std::size_t>(i) * d;
    float s = 0;
    for (std::size_t c = 0; c < d; ++c) s += r[c] * r[c];
    out[i] = s;
  }
}

}  // namespace km

namespace {

using km::row_norms;
using km::uniform01;

}  // namespace

namespace km {

// Squared distances of all n points to m <= 16 centres (the k-means++ candidates). An sgemm here
// repacked the whole n x d sample for every new centre, which cost more than the products.
void few_distances(std::size_t n, std::size_t d, const float* x, const float* xn, std::size_t m, const float* c,
                   const float* cn, float* dist) {
  constexpr long long kRows = 256;
  const long long chunks = (static_cast<long long>(n) + kRows - 1) / kRows;
#pragma omp parallel for schedule(static)
  for (long long b = 0; b < chunks; ++b) {
    const std::size_t i0 = static_cast<std::size_t>(b * kRows), rows = std::min<std::size_t>(kRows, n - i0);
    float* out = dist + i0 * m;
    small_dots(rows, d, x + i0 * d, m, c, out);
    for (std::size_t i = 0; i < rows; ++i)
      for (std::size_t j = 0; j < m; ++j) out[i * m + j] = std::max(0.0f, xn[i0 + i] + cn[j] - 2.0f * out[i * m + j]);
  }
}

// Greedy k-means++ (as scikit-learn): each new centre is the best of 2 + log(k) candidates drawn
// proportionally to D^2, judged by the potential it leaves.
void seed_kmeanspp(std::size_t n, std::size_t d, const float* x, const float* xn, const float* w, int k,
                   std::mt19937_64& rng, float* centroids, const DistanceFn* distances) {
  auto dist_to = [&](std::size_t m, const float* c, const float* cn, float* out) {
    if (distances)
      (*distances)(m, c, cn, out);
    else
      few_distances(n, d, x, xn, m, c, cn, out);
  };
  // With weights a point counts w times: drawn with probability w * D^2, potential sum(w * D^2).
  auto wt = [w](std::size_t i) { return w ? static_cast<double>(w[i]) : 1.0; };
  const int trials = 2 + static_cast<int>(std::log(static_cast<double>(k)));
  std::vector<float> closest(n);
  std::vector<float> cand_dist(n * static_cast<std::size_t>(trials));
  std::vector<float> cand(static_cast<std::size_t>(trials) * d), cand_n(static_cast<std::size_t>(trials));
  std::size_t first = static_cast<std::size_t>(uniform01(rng) * n);
  if (w) {
    std::vector<double> cw(n);
    double a = 0;
    for (std::size_t i = 0; i < n; ++i) cw[i] = (a += wt(i));
    first = static_cast<std::size_t>(std::upper_bound(cw.begin(), cw.end(), uniform01(rng) * a) - cw.begin());
  }
  if (first >= n) first = n - 1;
  std::copy(x + first * d, x + first * d + d, centroids);
  float cn0 = xn[first];
  dist_to(1, centroids, &cn0, closest.data());
  double pot = 0;
  for (std::size_t i = 0; i < n; ++i) pot += wt(i) * closest[i];
  std::vector<double> cum(n);
  for (int c = 1; c < k; ++c) {
    double acc = 0;
    for (std::size_t i = 0; i < n; ++i) cum[i] = (acc += wt(i) * closest[i]);
    std::vector<std::size_t> ids(static_cast<std::size_t>(trials));
    for (int t = 0; t < trials; ++t) {
      std::size_t id;
      if (acc <= 0) {
        id = static_cast<std::size_t>(uniform01(rng) * n);
      } else {
        double r = uniform01(rng) * acc;
        id = static_cast<std::size_t>(std::upper_bound(cum.begin(), cum.end(), r) - cum.begin());
      }
      if (id >= n) id = n - 1;
      ids[static_cast<std::size_t>(t)] = id;
      std::copy(x + id * d, x + id * d + d, cand.data() + static_cast<std::size_t>(t) * d);
      cand_n[static_cast<std::size_t>(t)] = xn[id];
    }
    dist_to(static_cast<std::size_t>(trials), cand.data(), cand_n.data(), cand_dist.data());
    int best = 0;
    double best_pot = std::numeric_limits<double>::infinity();
    for (int t = 0; t < trials; ++t) {
      double p = 0;
      for (std::size_t i = 0; i < n; ++i)
        p += wt(i) * std::min(closest[i], cand_dist[i * static_cast<std::size_t>(trials) + static_cast<std::size_t>(t)]);
      if (p < best_pot) {
        best_pot = p;
        best = t;
      }
    }
    for (std::size_t i = 0; i < n; ++i)
      closest[i] = std::min(closest[i], cand_dist[i * static_cast<std::size_t>(trials) + static_cast<std::size_t>(best)]);
    pot = best_pot;
    std::copy(cand.data() + static_cast<std::size_t>(best) * d, cand.data() + static_cast<std::size_t>(best + 1) * d,
              centroids + static_cast<std::size_t>(c) * d);
  }
  (void)pot;
}

double assign(std::size_t n, std::size_t d, const float* x, const float* xn, const float* w, int k, const float* c,
              std::int32_t* labels, float* mind) {
  std::vector<float> cn(static_cast<std::size_t>(k));
  row_norms(static_cast<std::size_t>(k), d, c, cn.data());
  return assign_rows(n, d, x, xn, w, static_cast<std::size_t>(k), c, cn.data(), labels, mind, [](std::size_t, const float*) {});
}

}  // namespace km

namespace {

using km::assign;
using km::seed_kmeanspp;

// s[j] += r[j], j < d: double sums of floats, vectorised in the AVX2 / AVX-512 clones.
__attribute__((target_clones("avx512f", "avx2", "default"))) void add_row(std::size_t d, const float* r, double* s) {
  for (std::size_t j = 0; j < d; ++j) s[j] += r[j];
}
__attribute__((target_clones("avx512f", "avx2", "default"))) void add_row_scaled(std::size_t d, const float* r, double a,
                                                                                  double* s) {
  for (std::size_t j = 0; j < d; ++j) s[j] += a * r[j];
}

// Centroids as means of their points; an empty cluster takes the point farthest from its centre
// (each such point used once), the usual re-seeding.
void update(std::size_t n, std::size_t d, const float* x, const float* w, int k, std::int32_t* labels, float* mind,
            float* c) {
  const std::size_t ku = static_cast<std::size_t>(k);
  std::vector<double> sum(ku * d, 0.0), mass(ku, 0.0);
  std::vector<std::size_t> count(ku, 0);
  // One pass in point order: every cluster's sum runs in point order, whatever the thread count.
  // It replaced grouping the points by cluster (a counting sort) with one cluster per thread: on a
  // local window's shape (n 27500, d 448, K 100) 5.0 ms on one thread against 6-8 ms on two, the
  // same sums bitwise — reading x once bounds it, the K·d sum rows (350 KB) stay in L2.
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t l = static_cast<std::size_t>(labels[i]);
    ++count[l];
    if (w) {
      add_row_scaled(d, x + i * d, w[i], sum.data() + l * d);
      mass[l] += w[i];
    } else {
      add_row(d, x + i * d, sum.data() + l * d);
    }
  }
  if (!w)
    for (std::size_t l = 0; l < ku; ++l) mass[l] = static_cast<double>(count[l]);
  for (std::size_t l = 0; l < ku; ++l) {
    if (count[l] > 0) continue;
    std::size_t far = 0;
    for (std::size_t i = 1; i < n; ++i)
      if (mind[i] > mind[far]) far = i;
    const std::size_t old = static_cast<std::size_t>(labels[far]);
    const float* r = x + far * d;
    const double wf = w ? static_cast<double>(w[far]) : 1.0;
    for (std::size_t j = 0; j < d; ++j) {
      sum[old * d + j] -= wf * r[j];
      sum[l * d + j] = wf * r[j];
    }
    --count[old];
    mass[old] -= wf;
    count[l] = 1;
    mass[l] = wf;
    labels[far] = static_cast<std::int32_t>(l);
    mind[far] = 0;
  }
  for (std::size_t l = 0; l < ku; ++l) {
    if (count[l] == 0 || !(mass[l] > 0)) continue;  // the donor emptied by re-seeding keeps its old centre
    for (std::size_t j = 0; j < d; ++j) c[l * d + j] = static_cast<float>(sum[l * d + j] / mass[l]);
  }
}

}  // namespace

km::LloydRun km::lloyd_reference(std::size_t n, std::size_t d, const float* x, const float* xn, const float* w, int k,
                                 int max_iter, double tol, float* c, std::int32_t* labels) {
  std::vector<float> mind(n);
  std::vector<std::int32_t> prev(n);
  double inertia = assign(n, d, x, xn, w, k, c, labels, mind.data());
  int it = 0;
  for (; it < max_iter; ++it) {
    prev.assign(labels, labels + n);
    update(n, d, x, w, k, labels, mind.data(), c);
    const double next = assign(n, d, x, xn, w, k, c, labels, mind.data());
    const bool same = std::equal(prev.begin(), prev.end(), labels);
    const double change = std::abs(inertia - next) / std::max(next, 1e-30);
    inertia = next;
    if (same || change < tol) {
      ++it;
      break;
    }
  }
  return {inertia, it};
}

void assign_nearest(std::size_t n, std::size_t d, const float* x, int k, const float* centroids,
                    std::int32_t* labels, float* dist) {
  no_dynamic_teams();
  std::vector<float> xn(n), md(n);
  row_norms(n, d, x, xn.data());
  assign(n, d, x, xn.data(), nullptr, k, centroids, labels, dist ? dist : md.data());
}

KMeansResult kmeans(std::size_t n, std::size_t d, const float* x, const KMeansParams& p, const float* weights) {
  no_dynamic_teams();  // the distance products are oneDNN matmuls planned for the full team
  if (n == 0) throw Error(ErrorKind::InvalidArgument, "", "k-means needs at least one point");
  if (d == 0) throw Error(ErrorKind::InvalidArgument, "", "k-means needs points of dimension >= 1");
  if (p.k <= 0) throw Error(ErrorKind::InvalidArgument, "", "k-means needs k >= 1");
  if (weights)
    for (std::size_t i = 0; i < n; ++i)
      if (!(weights[i] >= 0) || !std::isfinite(weights[i]))
        throw Error(ErrorKind::InvalidArgument, "", "k-means weights must be finite and >= 0");
  KMeansResult best;
  best.d = d;
  best.k = p.k;
  if (static_cast<std::size_t>(p.k) > n) {
    best.k = static_cast<int>(n);
    best.k_capped = true;
  }
  const int k = best.k;
  const std::size_t ku = static_cast<std::size_t>(k);
  std::vector<float> xn(n);
  row_norms(n, d, x, xn.data());
  std::mt19937_64 master(p.seed);
  best.inertia = std::numeric_limits<double>::infinity();
  std::vector<float> c(ku * d);
  std::vector<std::int32_t> labels(n);
  // k-means++ must read every point once per centre (n*d*K memory traffic), which dominated the
  // run time; seeding on a random sample of max(4096, 30K) points and then running Lloyd on all
  // points reaches the same inertia (bench/: within 0.2% of scikit-learn) several times faster.
  const std::size_t sample = km::seeding_sample(n, ku);
  const int runs = std::max(1, p.n_init);
  std::vector<std::uint64_t> run_seed(static_cast<std::size_t>(runs));
  for (std::uint64_t& r : run_seed) r = master();
  // Every restart's k-means++ seeding first, the restarts side by side (each on one thread): a
  // seeding forks per centre over its 4096-point sample, ~0.05 ms of work between two barriers,
  // and on a CPU shared with another process each such barrier waited milliseconds for a
  // descheduled thread (a 40-frame MobileNetV2 run beside another 2-thread job: 5.4-6.3 s of
  // local and 2.8-15 s of global clustering with 2 threads, 1.2 and 1.0 s with 1). A seeding's
  // result does not depend on the thread it runs on, so the labels stay those of any thread count.
  std::vector<float> seeds(static_cast<std::size_t>(runs) * ku * d);
  auto seed_run = [&](int run) {
    std::mt19937_64 rng(run_seed[static_cast<std::size_t>(run)]);
    float* out = seeds.data() + static_cast<std::size_t>(run) * ku * d;
    if (sample < n) {
      // Partial Fisher-Yates: `sample` distinct points, reproducible from the run's seed.
      std::vector<std::size_t> idx(n);
      for (std::size_t i = 0; i < n; ++i) idx[i] = i;
      for (std::size_t i = 0; i < sample; ++i) std::swap(idx[i], idx[i + static_cast<std::size_t>(uniform01(rng) * (n - i)) % (n - i)]);
      std::vector<float> xs(sample * d), xsn(sample), ws(weights ? sample : 0);
      for (std::size_t i = 0; i < sample; ++i) {
        std::copy(x + idx[i] * d, x + idx[i] * d + d, xs.begin() + static_cast<std::ptrdiff_t>(i * d));
        xsn[i] = xn[idx[i]];
        if (weights) ws[i] = weights[idx[i]];
      }
      seed_kmeanspp(sample, d, xs.data(), xsn.data(), weights ? ws.data() : nullptr, k, rng, out);
    } else {
      seed_kmeanspp(n, d, x, xn.data(), weights, k, rng, out);
    }
  };
  if (runs > 1 && omp_get_max_threads() > 1 && !omp_in_parallel()) {
#pragma omp parallel for schedule(dynamic, 1)
    for (int run = 0; run < runs; ++run) seed_run(run);
  } else {
    for (int run = 0; run < runs; ++run) seed_run(run);
  }
  for (int run = 0; run < runs; ++run) {
    std::copy(seeds.begin() + static_cast<std::ptrdiff_t>(static_cast<std::size_t>(run) * ku * d),
              seeds.begin() + static_cast<std::ptrdiff_t>(static_cast<std::size_t>(run + 1) * ku * d), c.begin());
    const km::LloydRun lr = km::lloyd(n, d, x, xn.data(), weights, k, p.max_iter, p.tol, c.data(), labels.data());
    const double inertia = lr.inertia;
    const int it = lr.iterations;
    if (inertia < best.inertia) {
      best.inertia = inertia;
      best.iterations = it;
      best.centroids = c;
      best.labels = labels;
    }
  }
  return best;
}

}  // namespace frontier_seg

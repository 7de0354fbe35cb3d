#include "frontier_seg/kmeans.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include <omp.h>

#include "backbones/onednn.hpp"
#include "clustering/block_products.hpp"
#include "clustering/kmeans_parts.hpp"
#include "common/simd_clones.hpp"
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
  few_distances_many(n, d, x, xn, 1, &m, &c, &cn, &dist);
}

// Each row block's products for every restart before the next block: the block stays in L1/L2
// while the restarts' candidates pass it, and the same small_dots() calls on the same blocks give
// each restart the bits few_distances() gives it alone.
void few_distances_many(std::size_t n, std::size_t d, const float* x, const float* xn, std::size_t runs, const std::size_t* m,
                        const float* const* c, const float* const* cn, float* const* dist) {
  constexpr long long kRows = 256;
  const long long chunks = (static_cast<long long>(n) + kRows - 1) / kRows;
#pragma omp parallel for schedule(static)
  for (long long b = 0; b < chunks; ++b) {
    const std::size_t i0 = static_cast<std::size_t>(b * kRows), rows = std::min<std::size_t>(kRows, n - i0);
    for (std::size_t r = 0; r < runs; ++r) {
      float* out = dist[r] + i0 * m[r];
      small_dots(rows, d, x + i0 * d, m[r], c[r], out);
      for (std::size_t i = 0; i < rows; ++i)
        for (std::size_t j = 0; j < m[r]; ++j) out[i * m[r] + j] = std::max(0.0f, xn[i0 + i] + cn[r][j] - 2.0f * out[i * m[r] + j]);
    }
  }
}

namespace {

// One restart of greedy k-means++ (as scikit-learn): each new centre is the best of `trials`
// candidates (scikit-learn: 2 + ln k) drawn proportionally to D^2, judged by the potential it
// leaves. Driven from outside so that several restarts can share each pass over the points:
// draw() names the candidates (cand, cand_n: `m` of them), take() reads their distances (n x m)
// and keeps the best.
class PlusPlus {
 public:
  PlusPlus(std::size_t n, std::size_t d, const float* x, const float* xn, const float* w, int k, int trials, std::mt19937_64& rng,
           float* centroids)
      : n_(n), d_(d), x_(x), xn_(xn), w_(w), k_(k), rng_(rng), out_(centroids), trials_(trials), closest_(n), cum_(n),
        cand_dist(n * static_cast<std::size_t>(trials_)), cand(static_cast<std::size_t>(trials_) * d),
        cand_n(static_cast<std::size_t>(trials_)) {}
  bool done() const { return c_ >= k_; }
  void draw() {
    if (c_ == 0) {
      // With weights a point counts w times: drawn with probability w * D^2, potential sum(w * D^2).
      std::size_t first = static_cast<std::size_t>(uniform01(rng_) * n_);
      if (w_) {
        double a = 0;
        for (std::size_t i = 0; i < n_; ++i) cum_[i] = (a += wt(i));
        first = static_cast<std::size_t>(std::upper_bound(cum_.begin(), cum_.end(), uniform01(rng_) * a) - cum_.begin());
      }
      if (first >= n_) first = n_ - 1;
      put(0, first);
      m = 1;
      return;
    }
    double acc = 0;
    for (std::size_t i = 0; i < n_; ++i) cum_[i] = (acc += wt(i) * closest_[i]);
    for (int t = 0; t < trials_; ++t) {
      std::size_t id;
      if (acc <= 0) {
        id = static_cast<std::size_t>(uniform01(rng_) * n_);
      } else {
        const double r = uniform01(rng_) * acc;
        id = static_cast<std::size_t>(std::upper_bound(cum_.begin(), cum_.end(), r) - cum_.begin());
      }
      if (id >= n_) id = n_ - 1;
      put(static_cast<std::size_t>(t), id);
    }
    m = static_cast<std::size_t>(trials_);
  }
  void take() {
    if (c_ == 0) {
      std::copy(cand_dist.begin(), cand_dist.begin() + static_cast<std::ptrdiff_t>(n_), closest_.begin());
      std::copy(cand.begin(), cand.begin() + static_cast<std::ptrdiff_t>(d_), out_);
      ++c_;
      return;
    }
    const std::size_t tr = static_cast<std::size_t>(trials_);
    std::size_t best = 0;
    double best_pot = std::numeric_limits<double>::infinity();
    for (std::size_t t = 0; t < tr; ++t) {
      double p = 0;
      for (std::size_t i = 0; i < n_; ++i) p += wt(i) * std::min(closest_[i], cand_dist[i * tr + t]);
      if (p < best_pot) {
        best_pot = p;
        best = t;
      }
    }
    for (std::size_t i = 0; i < n_; ++i) closest_[i] = std::min(closest_[i], cand_dist[i * tr + best]);
    std::copy(cand.begin() + static_cast<std::ptrdiff_t>(best * d_), cand.begin() + static_cast<std::ptrdiff_t>((best + 1) * d_),
              out_ + static_cast<std::size_t>(c_) * d_);
    ++c_;
  }

 private:
  double wt(std::size_t i) const { return w_ ? static_cast<double>(w_[i]) : 1.0; }
  void put(std::size_t t, std::size_t id) {
    std::copy(x_ + id * d_, x_ + id * d_ + d_, cand.begin() + static_cast<std::ptrdiff_t>(t * d_));
    cand_n[t] = xn_[id];
  }
  std::size_t n_, d_;
  const float *x_, *xn_, *w_;
  int k_;
  std::mt19937_64& rng_;
  float* out_;
  int trials_, c_ = 0;
  std::vector<float> closest_;
  std::vector<double> cum_;

 public:
  std::vector<float> cand_dist, cand, cand_n;  // the candidates drawn and their distances
  std::size_t m = 0;                           // how many were drawn
};

}  // namespace

int seeding_trials(int requested, int k) {
  if (requested < 0 || requested > kMaxSeedingTrials)
    throw Error(ErrorKind::InvalidArgument, "", "k-means seeding trials must be 0.." + std::to_string(kMaxSeedingTrials));
  return requested > 0 ? requested : 2 + static_cast<int>(std::log(static_cast<double>(k)));
}

void seed_kmeanspp(std::size_t n, std::size_t d, const float* x, const float* xn, const float* w, int k, int trials,
                   std::mt19937_64& rng, float* centroids) {
  PlusPlus pp(n, d, x, xn, w, k, trials, rng, centroids);
  while (!pp.done()) {
    pp.draw();
    few_distances(n, d, x, xn, pp.m, pp.cand.data(), pp.cand_n.data(), pp.cand_dist.data());
    pp.take();
  }
}

void seed_kmeanspp_many(std::size_t n, std::size_t d, const float* x, const float* xn, const float* w, int k, int trials,
                        std::size_t runs, std::mt19937_64* rngs, float* const* centroids) {
  std::vector<PlusPlus> pp;
  pp.reserve(runs);
  for (std::size_t r = 0; r < runs; ++r) pp.emplace_back(n, d, x, xn, w, k, trials, rngs[r], centroids[r]);
  std::vector<std::size_t> m(runs);
  std::vector<const float*> c, cn;
  std::vector<float*> out;
  for (PlusPlus& p : pp) {  // each restart's buffers stay where they are
    c.push_back(p.cand.data());
    cn.push_back(p.cand_n.data());
    out.push_back(p.cand_dist.data());
  }
  // Every restart takes k steps, so they stay in lockstep.
  for (int step = 0; step < k; ++step) {
    for (std::size_t r = 0; r < runs; ++r) {
      pp[r].draw();
      m[r] = pp[r].m;
    }
    few_distances_many(n, d, x, xn, runs, m.data(), c.data(), cn.data(), out.data());
    for (PlusPlus& p : pp) p.take();
  }
}

void seed_side_by_side(std::size_t n, std::size_t d, const float* x, const float* xn, const float* w, int k, int trials,
                       const std::vector<std::uint64_t>& run_seed, float* seeds) {
  const int runs = static_cast<int>(run_seed.size());
  const int groups = omp_get_max_threads() > 1 && !omp_in_parallel() ? std::min(runs, omp_get_max_threads()) : 1;
  std::vector<std::mt19937_64> rngs;
  std::vector<float*> out;
  for (int r = 0; r < runs; ++r) {
    rngs.emplace_back(run_seed[static_cast<std::size_t>(r)]);
    out.push_back(seeds + static_cast<std::size_t>(r) * static_cast<std::size_t>(k) * d);
  }
#pragma omp parallel for schedule(static, 1) if (groups > 1)
  for (int g = 0; g < groups; ++g) {
    const int lo = runs * g / groups, hi = runs * (g + 1) / groups;
    seed_kmeanspp_many(n, d, x, xn, w, k, trials, static_cast<std::size_t>(hi - lo), rngs.data() + lo, out.data() + lo);
  }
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
FS_CLONES_AVX512_AVX2 void add_row(std::size_t d, const float* r, double* s) {
  for (std::size_t j = 0; j < d; ++j) s[j] += r[j];
}
FS_CLONES_AVX512_AVX2 void add_row_scaled(std::size_t d, const float* r, double a,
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
  const int trials = km::seeding_trials(p.seeding_trials, k);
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
      seed_kmeanspp(sample, d, xs.data(), xsn.data(), weights ? ws.data() : nullptr, k, trials, rng, out);
    } else {
      seed_kmeanspp(n, d, x, xn.data(), weights, k, trials, rng, out);
    }
  };
  if (sample >= n && runs > 1) {
    km::seed_side_by_side(n, d, x, xn.data(), weights, k, trials, run_seed, seeds.data());
  } else if (runs > 1 && omp_get_max_threads() > 1 && !omp_in_parallel()) {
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

#include <gtest/gtest.h>
#include <omp.h>

#include <set>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numeric>
#include <random>

#include "clustering/assignment.hpp"
#include "clustering/kmeans_parts.hpp"
#include "frontier_seg/error.hpp"
#include "frontier_seg/kmeans.hpp"
#include "temporal/global_kmeans.hpp"
#include "test_util.hpp"

using namespace frontier_seg;

namespace {

// n points around k well-separated centres; returns the true assignment.
std::vector<float> blobs(std::size_t n, std::size_t d, int k, unsigned seed, std::vector<int>& truth) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> g(0.f, 0.05f);
  std::vector<float> centres = fst::random_floats(static_cast<std::size_t>(k) * d, seed + 1, -5, 5);
  std::vector<float> x(n * d);
  truth.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const int c = static_cast<int>(i % static_cast<std::size_t>(k));
    truth[i] = c;
    for (std::size_t j = 0; j < d; ++j) x[i * d + j] = centres[static_cast<std::size_t>(c) * d + j] + g(rng);
  }
  return x;
}

double naive_inertia(std::size_t n, std::size_t d, const float* x, const KMeansResult& r) {
  double s = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const float* c = r.centroids.data() + static_cast<std::size_t>(r.labels[i]) * d;
    for (std::size_t j = 0; j < d; ++j) s += (x[i * d + j] - c[j]) * (x[i * d + j] - c[j]);
  }
  return s;
}

}  // namespace

TEST(KMeans, RecoversSeparatedBlobs) {
  std::vector<int> truth;
  const std::size_t n = 3000, d = 16;
  std::vector<float> x = blobs(n, d, 8, 1, truth);
  KMeansParams p;
  p.k = 8;
  KMeansResult r = kmeans(n, d, x.data(), p);
  ASSERT_EQ(r.labels.size(), n);
  // Each true blob maps to exactly one cluster and vice versa.
  std::vector<std::set<int>> seen(8);
  for (std::size_t i = 0; i < n; ++i) seen[static_cast<std::size_t>(truth[i])].insert(r.labels[i]);
  std::set<int> all;
  for (const auto& s : seen) {
    EXPECT_EQ(s.size(), 1u);
    all.insert(*s.begin());
  }
  EXPECT_EQ(all.size(), 8u);
  EXPECT_NEAR(r.inertia, naive_inertia(n, d, x.data(), r), 1e-3 * r.inertia + 1e-3);
}

TEST(KMeans, DeterministicForSeedAndLabelsInRange) {
  std::vector<float> x = fst::random_floats(2000 * 8, 3);
  KMeansParams p;
  p.k = 13;
  p.seed = 42;
  KMeansResult a = kmeans(2000, 8, x.data(), p), b = kmeans(2000, 8, x.data(), p);
  EXPECT_EQ(a.labels, b.labels);
  EXPECT_EQ(a.centroids, b.centroids);
  for (auto l : a.labels) {
    EXPECT_GE(l, 0);
    EXPECT_LT(l, 13);
  }
  p.seed = 43;
  KMeansResult c = kmeans(2000, 8, x.data(), p);
  EXPECT_NE(a.labels, c.labels);
}

TEST(KMeans, KCappedAtPointCount) {
  std::vector<float> x = fst::random_floats(5 * 3, 9);
  KMeansParams p;
  p.k = 10;
  KMeansResult r = kmeans(5, 3, x.data(), p);
  EXPECT_TRUE(r.k_capped);
  EXPECT_EQ(r.k, 5);
  std::set<int> used(r.labels.begin(), r.labels.end());
  EXPECT_EQ(used.size(), 5u);  // five distinct points, five clusters
  EXPECT_NEAR(r.inertia, 0.0, 1e-6);
}

TEST(KMeans, DuplicatePointsDoNotLeaveNaNs) {
  // 100 copies of two points, asked for 5 clusters: empty clusters must be re-seeded without NaNs.
  std::vector<float> x;
  for (int i = 0; i < 100; ++i) x.insert(x.end(), {i % 2 ? 1.f : -1.f, 0.f});
  KMeansParams p;
  p.k = 5;
  KMeansResult r = kmeans(100, 2, x.data(), p);
  for (float v : r.centroids) EXPECT_FALSE(std::isnan(v));
  for (auto l : r.labels) EXPECT_LT(l, r.k);
  EXPECT_NEAR(r.inertia, 0.0, 1e-6);
}

TEST(KMeans, BadArgumentsThrow) {
  std::vector<float> x(4, 0.f);
  KMeansParams p;
  p.k = 0;
  EXPECT_THROW(kmeans(2, 2, x.data(), p), Error);
  p.k = 2;
  EXPECT_THROW(kmeans(0, 2, x.data(), p), Error);
}

TEST(KMeans, AssignNearestAgreesWithBruteForce) {
  std::vector<float> x = fst::random_floats(500 * 6, 1), c = fst::random_floats(7 * 6, 2);
  std::vector<std::int32_t> lab(500);
  std::vector<float> dist(500);
  assign_nearest(500, 6, x.data(), 7, c.data(), lab.data(), dist.data());
  for (std::size_t i = 0; i < 500; ++i) {
    int best = 0;
    double bd = 1e30;
    for (int k = 0; k < 7; ++k) {
      double s = 0;
      for (int j = 0; j < 6; ++j) s += std::pow(x[i * 6 + static_cast<std::size_t>(j)] - c[static_cast<std::size_t>(k) * 6 + static_cast<std::size_t>(j)], 2);
      if (s < bd) {
        bd = s;
        best = k;
      }
    }
    EXPECT_EQ(lab[i], best);
    EXPECT_NEAR(dist[i], bd, 1e-4);
  }
}

// Lloyd with Elkan's bounds against every point compared with every centre in every iteration,
// from the same seeds: the same labels, iterations and centres (the bounds only skip comparisons
// they prove useless), inertia to rounding — on unit-normalised descriptors as the pipeline's, in
// the backbones' dimensions, weighted and not, with an empty cluster to re-seed, on 1-3 threads.
// (These points have no near tie: two centres within the products' rounding of a point, which the
// two loops, summing in other orders, may break differently — about one point in 27000 per
// iteration in a real CamVid window.)
TEST(KMeans, BoundedLloydGivesTheFullAssignmentsResult) {
  struct Case {
    std::size_t n, d;
    int k;
    bool weighted, empty;
  };
  const int before = omp_get_max_threads();
  // (d 14, K 30: the colour backbone's shape, where the bounds would outweigh the points: every
  // assignment a full one.)
  for (const Case cs : {Case{3000, 448, 100, false, false}, Case{2500, 448, 50, true, false}, Case{1200, 14, 30, true, false},
                        Case{800, 768, 20, false, true}, Case{5000, 72, 64, true, true}, Case{1500, 24, 12, true, false},
                        Case{300, 33, 1, false, false}}) {
    SCOPED_TRACE("n " + std::to_string(cs.n) + " d " + std::to_string(cs.d) + " k " + std::to_string(cs.k));
    // Points around 12 directions, unit length: many near ties between centres, as in real windows.
    std::vector<float> dirs = fst::random_floats(12 * cs.d, static_cast<unsigned>(cs.d + cs.n), -1, 1);
    std::vector<float> x = fst::random_floats(cs.n * cs.d, static_cast<unsigned>(cs.n), -0.6f, 0.6f), w(cs.n);
    for (std::size_t i = 0; i < cs.n; ++i) {
      float* r = x.data() + i * cs.d;
      double s = 0;
      for (std::size_t j = 0; j < cs.d; ++j) {
        r[j] += dirs[(i % 12) * cs.d + j];
        s += static_cast<double>(r[j]) * r[j];
      }
      for (std::size_t j = 0; j < cs.d; ++j) r[j] = static_cast<float>(r[j] / std::sqrt(s));
      w[i] = static_cast<float>(1 + (i * 7919) % 500);
    }
    std::vector<float> xn(cs.n);
    km::row_norms(cs.n, cs.d, x.data(), xn.data());
    const std::size_t ku = static_cast<std::size_t>(cs.k);
    std::vector<float> seeds(ku * cs.d);
    for (std::size_t l = 0; l < ku; ++l)
      std::copy(x.begin() + static_cast<std::ptrdiff_t>((l * 37 % cs.n) * cs.d),
                x.begin() + static_cast<std::ptrdiff_t>((l * 37 % cs.n + 1) * cs.d), seeds.begin() + static_cast<std::ptrdiff_t>(l * cs.d));
    if (cs.empty) std::fill(seeds.begin(), seeds.begin() + static_cast<std::ptrdiff_t>(cs.d), 50.0f);  // nobody's nearest
    const float* wp = cs.weighted ? w.data() : nullptr;
    std::vector<float> cr = seeds;
    std::vector<std::int32_t> lr(cs.n);
    omp_set_num_threads(2);
    const km::LloydRun ref = km::lloyd_reference(cs.n, cs.d, x.data(), xn.data(), wp, cs.k, 60, 1e-7, cr.data(), lr.data());
    for (int t : {1, 2, 3, 0}) {
      // 0: two threads without the bounds: every assignment a full one.
      SCOPED_TRACE("threads " + std::to_string(t));
      omp_set_num_threads(t ? t : 2);
      std::vector<float> cb = seeds;
      std::vector<std::int32_t> lb(cs.n);
      const km::LloydRun got = km::lloyd(cs.n, cs.d, x.data(), xn.data(), wp, cs.k, 60, 1e-7, cb.data(), lb.data(),
                                         t != 0);
      EXPECT_EQ(lb, lr);
      EXPECT_EQ(got.iterations, ref.iterations);
      EXPECT_NEAR(got.inertia, ref.inertia, 1e-5 * ref.inertia);
      double err = 0, nrm = 0;
      for (std::size_t q = 0; q < cr.size(); ++q) {
        err += (cb[q] - cr[q]) * (cb[q] - cr[q]);
        nrm += cr[q] * cr[q];
      }
      EXPECT_LT(err, 1e-12 * nrm);
    }
    EXPECT_GE(ref.iterations, cs.k > 1 ? 2 : 1) << "the case should take several iterations";
  }
  omp_set_num_threads(before);
}

// n points in `groups` groups (point i in group i % groups) with integer weights 1 + i % wmod, also
// as floats (kmeans() takes float weights, global_kmeans() pixel counts).
static KMeansParams params(int k, int n_init, int max_iter, std::uint64_t seed) {
  KMeansParams p;
  p.k = k;
  p.n_init = n_init;
  p.max_iter = max_iter;
  p.seed = seed;
  return p;
}

static void weighted_groups(std::size_t n, std::size_t d, int groups, int wmod, std::mt19937& rng, std::vector<float>& x,
                     std::vector<std::uint32_t>& w, std::vector<float>& wf) {
  std::normal_distribution<float> nd(0.f, 1.f);
  x.resize(n * d);
  w.resize(n);
  wf.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const float c = static_cast<float>(i % static_cast<std::size_t>(groups));
    for (std::size_t j = 0; j < d; ++j) x[i * d + j] = c * (j % 3 == 0 ? 1.f : -0.5f) + nd(rng);
    w[i] = 1 + static_cast<std::uint32_t>(i % static_cast<std::size_t>(wmod));
    wf[i] = static_cast<float>(w[i]);
  }
}

// The global stage's k-means (exact fixed-point sums, built to give the same result on any number
// of ranks) gives kmeans()'s labels on one rank: same seeding, same assignments.
TEST(GlobalKMeans, OneRankMatchesKMeans) {
  std::mt19937 rng(11);
  for (std::size_t n : {std::size_t(900), std::size_t(7000)}) {  // below and above the seeding sample
    const std::size_t d = 24;
    std::vector<float> x, wf;
    std::vector<std::uint32_t> w;
    weighted_groups(n, d, 9, 17, rng, x, w, wf);
    const KMeansParams p = params(12, 3, 30, 5);
    const KMeansResult a = kmeans(n, d, x.data(), p, wf.data());
    Comm one;
    const GlobalKMeans b = global_kmeans(one, n, d, x.data(), w.data(), p);
    EXPECT_EQ(b.k, a.k);
    EXPECT_EQ(b.labels, a.labels) << n;
    EXPECT_NEAR(b.inertia, a.inertia, 1e-6 * a.inertia);
    ASSERT_EQ(b.centroids.size(), a.centroids.size());
    double err = 0, ref = 0;
    for (std::size_t i = 0; i < a.centroids.size(); ++i) {
      err += (a.centroids[i] - b.centroids[i]) * (a.centroids[i] - b.centroids[i]);
      ref += a.centroids[i] * a.centroids[i];
    }
    EXPECT_LT(err / ref, 1e-12) << "centroids of exact sums vs double sums";
  }
}

TEST(GlobalKMeans, RestartsSideBySideGiveTheResultOfAnyThreadCount) {
  // The restarts' seedings (kmeans() and global_kmeans()) and, on one rank, whole restarts run
  // on the threads side by side: centres, labels, inertia and iterations as with one thread.
  std::mt19937 rng(7);
  for (std::size_t n : {std::size_t(600), std::size_t(6000)}) {  // below and above the seeding sample
    const std::size_t d = 20;
    std::vector<float> x, wf;
    std::vector<std::uint32_t> w;
    weighted_groups(n, d, 7, 23, rng, x, w, wf);
    const KMeansParams p = params(9, 7, 40, 3);
    const int before = omp_get_max_threads();
    std::vector<KMeansResult> a;
    std::vector<GlobalKMeans> g;
    for (int t : {1, 2, 3}) {
      omp_set_num_threads(t);
      a.push_back(kmeans(n, d, x.data(), p, wf.data()));
      Comm one;
      g.push_back(global_kmeans(one, n, d, x.data(), w.data(), p));
    }
    omp_set_num_threads(before);
    for (std::size_t t = 1; t < a.size(); ++t) {
      SCOPED_TRACE("n " + std::to_string(n) + ", threads " + std::to_string(t + 1));
      EXPECT_EQ(a[t].labels, a[0].labels);
      EXPECT_EQ(a[t].centroids, a[0].centroids);
      EXPECT_EQ(a[t].inertia, a[0].inertia);
      EXPECT_EQ(a[t].iterations, a[0].iterations);
      EXPECT_EQ(g[t].labels, g[0].labels);
      EXPECT_EQ(g[t].centroids, g[0].centroids);
      EXPECT_EQ(g[t].inertia, g[0].inertia);
      EXPECT_EQ(g[t].iterations, g[0].iterations);
    }
    EXPECT_EQ(g[0].labels, a[0].labels);
  }
}

TEST(KMeans, SeedingInLockstepGivesEachRestartsOwnSeeds) {
  // seed_side_by_side() (the restarts in lockstep, one pass over the points per step for all of
  // them, a group of restarts per thread) against one seed_kmeanspp() per restart: the same bits,
  // weighted or not, for thread counts that do and do not divide the restarts, K = 1 too. d = 48
  // takes the blocked AVX-512 products where the CPU has them, d = 20 the portable ones.
  std::mt19937_64 g(11);
  for (std::size_t d : {std::size_t(48), std::size_t(20)})
    for (int k : {1, 7, 30})
      for (bool weighted : {false, true})
      for (int trials : {km::seeding_trials(0, k), 32}) {
        const std::size_t n = 700;
        std::vector<float> x = fst::random_floats(n * d, static_cast<unsigned>(d + static_cast<std::size_t>(k)), -1, 1), xn(n), w(n);
        for (float& v : w) v = static_cast<float>(1 + g() % 5000);
        km::row_norms(n, d, x.data(), xn.data());
        std::vector<std::uint64_t> seeds(5);
        for (auto& s : seeds) s = g();
        const float* wp = weighted ? w.data() : nullptr;
        const std::size_t per = static_cast<std::size_t>(k) * d;
        std::vector<float> one(seeds.size() * per);
        for (std::size_t r = 0; r < seeds.size(); ++r) {
          std::mt19937_64 rng(seeds[r]);
          km::seed_kmeanspp(n, d, x.data(), xn.data(), wp, k, trials, rng, one.data() + r * per);
        }
        const int before = omp_get_max_threads();
        for (int t : {1, 2, 3}) {
          omp_set_num_threads(t);
          std::vector<float> many(seeds.size() * per, -1.0f);
          km::seed_side_by_side(n, d, x.data(), xn.data(), wp, k, trials, seeds, many.data());
          EXPECT_EQ(many, one) << "d " << d << " k " << k << " weighted " << weighted << " trials " << trials << " threads " << t;
        }
        omp_set_num_threads(before);
      }
}

TEST(KMeans, MoreSeedingTrialsLeaveALowerPotential) {
  // Greedy k-means++ keeps, of its candidates for each new centre, the one leaving the lowest
  // potential (sum of w D^2); more candidates leave less on average over draws, and the spread of
  // that potential over draws narrows (--seeding-trials). Mixture data with clusters of very
  // different mass, as pixel-weighted segments are.
  const std::size_t n = 1500, d = 16;
  const int k = 12;
  std::mt19937_64 g(5);
  std::normal_distribution<float> nd(0.0f, 0.3f);
  std::vector<float> x(n * d), xn(n), w(n);
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t c = (i * 7) % 20;  // 20 blobs on the axes
    for (std::size_t j = 0; j < d; ++j) x[i * d + j] = nd(g) + (j == c % d ? (c < d ? 4.0f : -4.0f) : 0.0f);
    w[i] = static_cast<float>(1 + (c % 5) * (c % 5) * 40);
  }
  km::row_norms(n, d, x.data(), xn.data());
  auto potential = [&](const std::vector<float>& c) {
    std::vector<float> cn(static_cast<std::size_t>(k)), dist(n * static_cast<std::size_t>(k));
    km::row_norms(static_cast<std::size_t>(k), d, c.data(), cn.data());
    km::few_distances(n, d, x.data(), xn.data(), static_cast<std::size_t>(k), c.data(), cn.data(), dist.data());
    double p = 0;
    for (std::size_t i = 0; i < n; ++i)
      p += w[i] * *std::min_element(dist.begin() + static_cast<std::ptrdiff_t>(i * k), dist.begin() + static_cast<std::ptrdiff_t>((i + 1) * k));
    return p;
  };
  auto stats = [&](int trials, double& mean, double& sd) {
    std::vector<double> p;
    for (std::uint64_t s = 0; s < 40; ++s) {
      std::mt19937_64 rng(1000 + s);
      std::vector<float> c(static_cast<std::size_t>(k) * d);
      km::seed_kmeanspp(n, d, x.data(), xn.data(), w.data(), k, trials, rng, c.data());
      p.push_back(potential(c));
    }
    mean = std::accumulate(p.begin(), p.end(), 0.0) / static_cast<double>(p.size());
    double v = 0;
    for (double q : p) v += (q - mean) * (q - mean);
    sd = std::sqrt(v / static_cast<double>(p.size()));
  };
  double m_few = 0, s_few = 0, m_many = 0, s_many = 0;
  stats(km::seeding_trials(0, k), m_few, s_few);
  stats(32, m_many, s_many);
  EXPECT_EQ(km::seeding_trials(0, k), 4);  // 2 + ln 12
  EXPECT_LT(m_many, m_few);
  EXPECT_LT(s_many, s_few);
  KMeansParams kp;
  kp.k = k;
  kp.seeding_trials = -1;
  EXPECT_THROW(kmeans(n, d, x.data(), kp), Error);
}

TEST(GlobalKMeans, FixedPointSumsAreExactOnEveryPath) {
  // The split 64-bit sums (and their fallback for large weights) against one 128-bit
  // multiply-add per entry.
  std::mt19937 rng(3);
  for (const double wmax : {1.0, 262144.0, 4294967295.0})
    for (const double amp : {1.0, 1000.0}) {
      const std::size_t n = 700, d = 37;
      const int k = 6;
      std::vector<float> x(n * d);
      std::normal_distribution<float> nd(0.f, static_cast<float>(amp));
      for (auto& v : x) v = nd(rng);
      std::vector<std::uint32_t> w(n);
      std::vector<std::int32_t> lab(n);
      for (std::size_t i = 0; i < n; ++i) {
        w[i] = static_cast<std::uint32_t>(1 + (rng() % static_cast<std::uint64_t>(wmax)));
        lab[i] = static_cast<std::int32_t>(rng() % k);
      }
      double maxabs = 0, maxw = 0;
      for (float v : x) maxabs = std::max(maxabs, static_cast<double>(std::fabs(v)));
      for (auto v : w) maxw = std::max(maxw, static_cast<double>(v));
      const int e = static_cast<int>(std::ceil(std::log2(maxabs)));
      const double scale = std::ldexp(1.0, std::clamp(60 - e, 0, 40));
      std::vector<Int128> got(static_cast<std::size_t>(k) * d, 0), want(got.size(), 0);
      add_fixed_point_sums(n, d, x.data(), w.data(), lab.data(), k, scale, maxabs, maxw, got.data());
      for (std::size_t i = 0; i < n; ++i)
        for (std::size_t j = 0; j < d; ++j) {
          const double t = static_cast<double>(x[i * d + j]) * scale;
          want[static_cast<std::size_t>(lab[i]) * d + j] +=
              static_cast<Int128>(w[i]) * static_cast<Int128>(static_cast<std::int64_t>(t + std::copysign(0.5, t)));
        }
      EXPECT_TRUE(got == want) << "max weight " << wmax << ", |x| ~ " << amp;
      std::vector<Int128> unweighted(got.size(), 0), ref(got.size(), 0);
      add_fixed_point_sums(n, d, x.data(), nullptr, lab.data(), k, scale, maxabs, 1, unweighted.data());
      for (std::size_t i = 0; i < n; ++i)
        for (std::size_t j = 0; j < d; ++j) {
          const double t = static_cast<double>(x[i * d + j]) * scale;
          ref[static_cast<std::size_t>(lab[i]) * d + j] += static_cast<std::int64_t>(t + std::copysign(0.5, t));
        }
      EXPECT_TRUE(unweighted == ref) << "unweighted, |x| ~ " << amp;
    }
}

TEST(MinCostAssignment, MatchesBruteForceOnRandomMatrices) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0, 10);
  for (int n = 1; n <= 7; ++n)
    for (int trial = 0; trial < 20; ++trial) {
      std::vector<double> c(static_cast<std::size_t>(n * n));
      for (auto& v : c) v = trial % 3 == 0 ? std::floor(u(rng)) : u(rng);  // with ties, too
      const std::vector<int> col = min_cost_assignment(n, c.data());
      std::vector<int> seen(static_cast<std::size_t>(n), 0);
      double got = 0;
      for (int i = 0; i < n; ++i) {
        ASSERT_GE(col[static_cast<std::size_t>(i)], 0);
        ASSERT_LT(col[static_cast<std::size_t>(i)], n);
        ++seen[static_cast<std::size_t>(col[static_cast<std::size_t>(i)])];
        got += c[static_cast<std::size_t>(i * n + col[static_cast<std::size_t>(i)])];
      }
      for (int s : seen) ASSERT_EQ(s, 1) << "not a permutation";
      std::vector<int> perm(static_cast<std::size_t>(n));
      std::iota(perm.begin(), perm.end(), 0);
      double best = 1e300;
      do {
        double t = 0;
        for (int i = 0; i < n; ++i) t += c[static_cast<std::size_t>(i * n + perm[static_cast<std::size_t>(i)])];
        best = std::min(best, t);
      } while (std::next_permutation(perm.begin(), perm.end()));
      EXPECT_NEAR(got, best, 1e-9) << "n " << n << " trial " << trial;
    }
}

TEST(KMeansSeeding, BlockedDotKernelGivesTheReferenceBits) {
  // The k-means++ distance passes run a register-blocked AVX-512 kernel; the seeding (and so
  // every label) stays what the reference kernel gives only if each product is the same float.
  if (!km::small_dots_blocked()) GTEST_SKIP() << "skipped: this CPU has no AVX-512, small_dots runs the reference kernel";
  for (std::size_t d : {448u, 768u, 384u, 1024u, 16u, 32u, 14u, 37u, 1u}) {
    for (std::size_t m : {1u, 4u, 5u, 6u, 7u, 13u, 16u}) {
      for (std::size_t rows : {1u, 3u, 4u, 9u, 256u}) {
        const std::vector<float> x = fst::random_floats(rows * d, static_cast<unsigned>(d * 31 + m * 7 + rows), -2, 2);
        const std::vector<float> c = fst::random_floats(m * d, static_cast<unsigned>(d + m + rows), -2, 2);
        std::vector<float> want(rows * m, -1.f), got(rows * m, -2.f);
        km::small_dots_reference(rows, d, x.data(), m, c.data(), want.data());
        km::small_dots(rows, d, x.data(), m, c.data(), got.data());  // the blocked kernel where d % 16 == 0
        ASSERT_EQ(0, std::memcmp(want.data(), got.data(), want.size() * sizeof(float)))
            << "d " << d << " m " << m << " rows " << rows;
      }
    }
  }
}

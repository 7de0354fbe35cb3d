#include "temporal/online_bank.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "frontier_seg/kmeans.hpp"

namespace frontier_seg {

OnlineBank::OnlineBank(int K, std::size_t d, const OnlineParams& params, std::uint64_t seed)
    : K_(K), d_(d), p_(params), seed_(seed) {}

std::size_t OnlineBank::bytes() const {
  std::size_t b = centroids_.size() * sizeof(float);
  for (const Window& w : reservoir_) b += (w.x.size() + w.w.size()) * sizeof(float);
  return b;
}

namespace {
// Pixel-weighted k-means of `rows` (greedy k-means++ seeding with `trials` candidates per centre,
// our deterministic k-means).
KMeansResult cluster_rows(const std::vector<float>& x, const std::vector<float>& w, std::size_t d, int k, std::uint64_t seed,
                          int trials) {
  KMeansParams kp;
  kp.k = k;
  kp.n_init = 3;
  kp.max_iter = 50;
  kp.seed = seed;
  kp.seeding_trials = trials;
  return kmeans(w.size(), d, x.data(), kp, w.data());
}

// Per cluster: the pixel-weighted sum of its members' rows and their pixels.
void member_sums(std::size_t n, std::size_t d, const float* x, const float* w, const std::int32_t* lab, int k, std::vector<double>& sum,
                 std::vector<double>& mass) {
  sum.assign(static_cast<std::size_t>(k) * d, 0.0);
  mass.assign(static_cast<std::size_t>(k), 0.0);
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t c = static_cast<std::size_t>(lab[i]);
    mass[c] += w[i];
    for (std::size_t j = 0; j < d; ++j) sum[c * d + j] += static_cast<double>(w[i]) * x[i * d + j];
  }
}
}  // namespace

void OnlineBank::absorb(std::size_t m, const float* x, const std::uint32_t* pixels) {
  const std::uint64_t wseed = seed_ * 0x9E3779B97F4A7C15ull + 0x5bd1e995ull * (++windows_);
  Window win;
  win.x.assign(x, x + m * d_);
  win.w.resize(m);
  for (std::size_t i = 0; i < m; ++i) win.w[i] = static_cast<float>(pixels[i]);
  if (m == 0) return;
  if (centroids_.empty()) {
    // The first window opens the bank with a share of K; the rest waits for terrain to come.
    const int k = std::max(1, std::min<int>(static_cast<int>(std::lround(p_.initial_fraction * K_)), static_cast<int>(m)));
    add_centroids(cluster_rows(win.x, win.w, d_, k, wseed, p_.seeding_trials).centroids);
  } else if ((clusters() < K_ || p_.merges > 0) && threshold_ > 0) {
    std::vector<std::int32_t> lab(m);
    std::vector<float> dist(m);
    assign_nearest(m, d_, win.x.data(), clusters(), centroids_.data(), lab.data(), dist.data());
    std::vector<float> nx, nw, nd;  // the novel segments, their pixels and distances to the bank
    for (std::size_t i = 0; i < m; ++i)
      if (dist[i] > threshold_) {
        nx.insert(nx.end(), win.x.begin() + static_cast<std::ptrdiff_t>(i * d_), win.x.begin() + static_cast<std::ptrdiff_t>((i + 1) * d_));
        nw.push_back(win.w[i]);
        nd.push_back(dist[i]);
      }
    // A few novel fragments are noise; new terrain shows up as several segments.
    if (nw.size() >= 3) {
      const int want = std::max<int>(1, static_cast<int>(nw.size()) / 8);
      const int room = K_ - clusters();
      const int merges = p_.update == "mean" ? p_.merges : 0;
      // Ids are 16-bit labels: none past 65535.
      const int k = static_cast<int>(std::min<std::int64_t>(std::min(want, room + merges), kMaxIds - next_id_));
      if (k > 0) add_centroids(make_room(cluster_rows(nx, nw, d_, k, wseed, p_.seeding_trials), room, nx, nw, nd, wseed).centroids);
    }
  }
  if (p_.update == "mean") {
    running_mean(win.x, win.w);
    return;
  }
  reservoir_rows_ += m;
  reservoir_.push_back(std::move(win));
  while (reservoir_.size() > 1 && reservoir_rows_ > static_cast<std::size_t>(p_.reservoir)) {
    reservoir_rows_ -= reservoir_.front().w.size();
    reservoir_.pop_front();
  }
  refit();
}

std::vector<std::int32_t> OnlineBank::label(std::size_t m, const float* x) const {
  std::vector<std::int32_t> lab(m);
  if (m > 0) assign_nearest(m, d_, x, clusters(), centroids_.data(), lab.data(), nullptr);
  for (auto& l : lab) l = ids_[static_cast<std::size_t>(l)];
  return lab;
}

// New centroids (rows of c) join the bank, each under a new id.
void OnlineBank::add_centroids(const std::vector<float>& c) {
  centroids_.insert(centroids_.end(), c.begin(), c.end());
  for (std::size_t q = 0; q < c.size() / d_; ++q) {
    ids_.push_back(next_id_++);
    born_.push_back(windows_);
    mass_.push_back(0.0);  // until it takes segments in
  }
}

// `km`: the k-means of the novel segments (x, w; nd their distances to the bank) into more clusters
// than the bank has `room` for. A full bank makes room by merging its closest pairs, each only
// while it costs less than the new cluster it makes room for gains: the pixel-weighted squared
// distance the merge adds per window (at its clusters' pixels per window so far) against what one
// more centroid takes off this window's novel segments (the k-means of j against j - 1 clusters of
// them, each segment at the nearer of the bank and the new centroids; 0 clusters: the bank). So a
// scene seen again and again, whose outliers come back every window, does not trade its clusters
// for them. Returns the new clusters that fit after the merges.
KMeansResult OnlineBank::make_room(KMeansResult km, int room, const std::vector<float>& x, const std::vector<float>& w,
                                   const std::vector<float>& nd, std::uint64_t seed) {
  if (km.k <= room) return km;
  const int k = km.k;
  std::vector<KMeansResult> by_k(static_cast<std::size_t>(k) + 1);  // the k-means of j clusters, as needed
  by_k[static_cast<std::size_t>(k)] = std::move(km);
  std::vector<double> cost(static_cast<std::size_t>(k) + 1, -1.0);
  std::vector<std::int32_t> lab(w.size());
  std::vector<float> dj(w.size());
  auto result = [&](int j) -> KMeansResult& {
    KMeansResult& r = by_k[static_cast<std::size_t>(j)];
    if (r.k == 0 && j > 0) r = cluster_rows(x, w, d_, j, seed, p_.seeding_trials);
    return r;
  };
  auto cost_with = [&](int j) {
    double& c = cost[static_cast<std::size_t>(j)];
    if (c < 0) {
      if (j > 0) assign_nearest(w.size(), d_, x.data(), result(j).k, result(j).centroids.data(), lab.data(), dj.data());
      c = novel_cost(w, nd, j > 0 ? dj.data() : nullptr);
    }
    return c;
  };
  int made = room;
  while (made < k) {
    int a = -1, b = -1;
    if (!(cheapest_merge(a, b) < cost_with(made) - cost_with(made + 1))) break;
    merge(a, b);
    ++made;
  }
  return made > 0 ? std::move(result(made)) : KMeansResult{};
}

// Ward's criterion per window: merging a and b adds r_a r_b / (r_a + r_b) |c_a - c_b|^2 of
// pixel-weighted squared distance, r being a centroid's pixels per window since it opened. O(K^2 d)
// (50 x 50 x 448: ~0.5 M multiply-adds). Returns the cheapest pair's cost (infinity: fewer than 2).
double OnlineBank::cheapest_merge(int& ba, int& bb) const {
  const int k = clusters();
  double best = std::numeric_limits<double>::infinity();
  auto rate = [&](int c) {
    return mass_[static_cast<std::size_t>(c)] / static_cast<double>(windows_ - born_[static_cast<std::size_t>(c)] + 1);
  };
  for (int a = 0; a < k; ++a)
    for (int b = a + 1; b < k; ++b) {
      double dd = 0;
      for (std::size_t j = 0; j < d_; ++j) {
        const double t = static_cast<double>(centroids_[static_cast<std::size_t>(a) * d_ + j]) - centroids_[static_cast<std::size_t>(b) * d_ + j];
        dd += t * t;
      }
      const double ra = rate(a), rb = rate(b);
      const double cost = ra + rb > 0 ? ra * rb / (ra + rb) * dd : 0.0;
      if (cost < best) {
        best = cost;
        ba = a;
        bb = b;
      }
    }
  return best;
}

// a and b become one centroid at their pixel-weighted mean under the heavier one's id; the other
// id is retired: frames already emitted keep it, no later frame gets it.
void OnlineBank::merge(int a, int b) {
  if (mass_[static_cast<std::size_t>(b)] > mass_[static_cast<std::size_t>(a)]) std::swap(a, b);
  const double ma = mass_[static_cast<std::size_t>(a)], mb = mass_[static_cast<std::size_t>(b)];
  if (ma + mb > 0)
    for (std::size_t j = 0; j < d_; ++j) {
      float& ca = centroids_[static_cast<std::size_t>(a) * d_ + j];
      ca = static_cast<float>((ma * ca + mb * centroids_[static_cast<std::size_t>(b) * d_ + j]) / (ma + mb));
    }
  mass_[static_cast<std::size_t>(a)] = ma + mb;
  born_[static_cast<std::size_t>(a)] = std::min(born_[static_cast<std::size_t>(a)], born_[static_cast<std::size_t>(b)]);
  centroids_.erase(centroids_.begin() + static_cast<std::ptrdiff_t>(static_cast<std::size_t>(b) * d_),
                   centroids_.begin() + static_cast<std::ptrdiff_t>(static_cast<std::size_t>(b + 1) * d_));
  mass_.erase(mass_.begin() + b);
  ids_.erase(ids_.begin() + b);
  born_.erase(born_.begin() + b);
}

// The novel segments' pixel-weighted squared distance to the bank (their nearest centroid), or to
// the bank with new centroids at distances `to_new` from them.
double OnlineBank::novel_cost(const std::vector<float>& w, const std::vector<float>& dist, const float* to_new) {
  double c = 0;
  for (std::size_t i = 0; i < w.size(); ++i) c += static_cast<double>(w[i]) * (to_new ? std::min(dist[i], to_new[i]) : dist[i]);
  return c;
}

// Each centroid the pixel-weighted mean of every segment it has taken in (MacQueen's online
// k-means, one window at a time): its step shrinks as its mass grows, so an id's centre settles
// where its terrain lies instead of drifting to whatever the recent windows hold. Against the
// reservoir refit (quality benchmark, MobileNetV2, --window 10, 3 seeds): the concatenated streams
// camvid-all 34.9 vs 32.8 and ycor-all 31.1 vs 30.3, the 7 single sets 34.16 vs 34.16 on average.
void OnlineBank::running_mean(const std::vector<float>& x, const std::vector<float>& w) {
  const std::size_t n = w.size();
  const int k = clusters();
  std::vector<std::int32_t> lab(n);
  std::vector<float> dist(n);
  assign_nearest(n, d_, x.data(), k, centroids_.data(), lab.data(), dist.data());
  std::vector<double> sum, add;
  member_sums(n, d_, x.data(), w.data(), lab.data(), k, sum, add);
  for (std::size_t i = 0; i < n; ++i) {
    spread_sum_ += static_cast<double>(w[i]) * dist[i];
    spread_mass_ += w[i];
  }
  for (std::size_t c = 0; c < static_cast<std::size_t>(k); ++c) {
    if (add[c] <= 0) continue;
    const double m = mass_[c] + add[c];
    for (std::size_t j = 0; j < d_; ++j)
      centroids_[c * d_ + j] = static_cast<float>((mass_[c] * centroids_[c * d_ + j] + sum[c * d_ + j]) / m);
    mass_[c] = m;
  }
  threshold_ = spread_mass_ > 0 ? p_.novelty * spread_sum_ / spread_mass_ : 0;
}

void OnlineBank::refit() {
  std::vector<float> x;
  std::vector<float> w;
  x.reserve(reservoir_rows_ * d_);
  for (const Window& win : reservoir_) {
    x.insert(x.end(), win.x.begin(), win.x.end());
    w.insert(w.end(), win.w.begin(), win.w.end());
  }
  const std::size_t n = w.size();
  const int k = clusters();
  std::vector<std::int32_t> lab(n);
  std::vector<float> dist(n);
  std::vector<double> sum, mass;
  for (int it = 0; it < p_.refit_iterations; ++it) {
    assign_nearest(n, d_, x.data(), k, centroids_.data(), lab.data(), dist.data());
    member_sums(n, d_, x.data(), w.data(), lab.data(), k, sum, mass);
    for (std::size_t c = 0; c < static_cast<std::size_t>(k); ++c)
      if (mass[c] > 0)
        for (std::size_t j = 0; j < d_; ++j) centroids_[c * d_ + j] = static_cast<float>(sum[c * d_ + j] / mass[c]);
  }
  // Novelty threshold: a multiple of the pixel-weighted mean squared distance of the reservoir's
  // segments to their centroids (the bank's own spread).
  assign_nearest(n, d_, x.data(), k, centroids_.data(), lab.data(), dist.data());
  double wd = 0, wt = 0;
  for (std::size_t i = 0; i < n; ++i) {
    wd += static_cast<double>(w[i]) * dist[i];
    wt += w[i];
  }
  threshold_ = wt > 0 ? p_.novelty * wd / wt : 0;
}

}  // namespace frontier_seg

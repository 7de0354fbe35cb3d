#include "temporal/global_kmeans.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <unordered_map>

#include <omp.h>

#include "clustering/kmeans_parts.hpp"
#include "common/simd_clones.hpp"
#include "common/threads.hpp"
#include "frontier_seg/error.hpp"

namespace frontier_seg {

namespace {

using i128 = Int128;

// Inertia terms are w * D^2 on a 2^-20 grid: exact integers, so their sum is the same in any order.
constexpr double kInertiaScale = 1048576.0;

// Rounds half away from zero, inline and branch-free: with std::llround (a libm call) the global
// stage took 0.87 s on YCOR-1 (MobileNetV2, 100 frames), with this 0.62 s; a sign branch was
// slower still (1.24 s: signs are random). |v * scale| <= 2^61 by the choice of scale.
inline i128 fixed(double v, double scale) {
  const double t = v * scale;
  return static_cast<i128>(static_cast<std::int64_t>(t + std::copysign(0.5, t)));  // branch-free
}

struct Shard {
  Comm& comm;
  std::size_t n_local, d, offset = 0, n = 0;
  const float* x;
  const std::uint32_t* w;
  std::vector<std::size_t> counts;  // per rank

  int owner(std::size_t g) const {
    std::size_t o = 0;
    for (std::size_t r = 0; r < counts.size(); ++r) {
      if (g < o + counts[r]) return static_cast<int>(r);
      o += counts[r];
    }
    return static_cast<int>(counts.size()) - 1;
  }
};

// The rows kmeans() seeds on (a partial Fisher-Yates sample of the global indices, or all),
// gathered onto rank `root`: each owner packs its rows (and weights) in sample order, the packs
// are gathered in rank order and the root puts each row back in its sample position.
void gather_sample(Shard& s, const std::vector<std::size_t>& idx, int root, std::vector<float>& xs, std::vector<float>& ws) {
  const std::size_t m = idx.size(), row = s.d + 1, ranks = s.counts.size();
  std::vector<std::vector<std::size_t>> pos(ranks);  // sample positions held by each rank
  for (std::size_t i = 0; i < m; ++i) pos[static_cast<std::size_t>(s.owner(idx[i]))].push_back(i);
  std::vector<std::size_t> bytes(ranks), first(ranks + 1, 0);
  for (std::size_t r = 0; r < ranks; ++r) {
    bytes[r] = pos[r].size() * row * 4;
    first[r + 1] = first[r] + pos[r].size();
  }
  std::vector<float> packed(m * row);
  const std::size_t me = static_cast<std::size_t>(s.comm.rank());
  for (std::size_t t = 0; t < pos[me].size(); ++t) {
    const std::size_t li = idx[pos[me][t]] - s.offset;
    float* dst = packed.data() + (first[me] + t) * row;
    std::copy(s.x + li * s.d, s.x + (li + 1) * s.d, dst);
    dst[s.d] = s.w ? static_cast<float>(s.w[li]) : 1.0f;
  }
  s.comm.gather_in_place(packed.data(), bytes, root);
  if (s.comm.rank() != root) return;
  xs.resize(m * s.d);
  ws.resize(m);
  for (std::size_t r = 0; r < ranks; ++r)
    for (std::size_t t = 0; t < pos[r].size(); ++t) {
      const float* src = packed.data() + (first[r] + t) * row;
      std::copy(src, src + s.d, xs.data() + pos[r][t] * s.d);
      ws[pos[r][t]] = src[s.d];
    }
}

// w * round(x * scale) split as w * hi * 2^s + w * lo (0 <= lo < 2^s) into two 64-bit sums per
// entry, which AVX-512 multiplies and adds 8 lanes at a time (vpmullq); the 128-bit sums take them
// before they could overflow. The centroid sums of 5000 segments x 448 into 50 clusters: 2.0 ms
// per Lloyd iteration with one 128-bit multiply-add per entry, 0.6 ms this way.
FS_CLONES_X86_64_V4 void add_split_row(std::size_t d, const float* x, double scale, int s,
                                                                                std::int64_t w, std::int64_t* hi, std::int64_t* lo) {
  const std::int64_t mask = (std::int64_t{1} << s) - 1;
  for (std::size_t j = 0; j < d; ++j) {
    const double t = static_cast<double>(x[j]) * scale;
    const std::int64_t f = static_cast<std::int64_t>(t + std::copysign(0.5, t));  // as fixed()
    hi[j] += w * (f >> s);
    lo[j] += w * (f & mask);
  }
}

}  // namespace

void add_fixed_point_sums(std::size_t n, std::size_t d, const float* x, const std::uint32_t* w, const std::int32_t* labels,
                          int k, double scale, double max_abs, double max_w, Int128* sums) {
  const std::size_t kd = static_cast<std::size_t>(k) * d;
  // |f| <= F; with the split near sqrt(F) a term is at most max_w * 2^s; flush every `batch` points.
  const double F = max_abs * scale + 1, maxw = std::max(max_w, 1.0);
  const int s = std::clamp(static_cast<int>(std::ceil(std::log2(F) / 2)), 1, 40);
  const double term = maxw * std::max(std::ldexp(1.0, s), F / std::ldexp(1.0, s) + 1);
  const double batch = std::floor(std::ldexp(1.0, 62) / term);
  const int threads = omp_get_max_threads();
  std::vector<std::vector<i128>> part(static_cast<std::size_t>(threads));
  // Each thread adds a contiguous range of points into its own copy, the copies are added up: the
  // integers are exact whatever the split.
#pragma omp parallel
  {
    std::vector<i128>& a = part[static_cast<std::size_t>(omp_get_thread_num())];
    a.assign(kd, 0);
    if (batch >= 64) {
      std::vector<std::int64_t> hi(kd, 0), lo(kd, 0);
      std::size_t pending = 0;
      const i128 unit = static_cast<i128>(1) << s;  // a multiply, not a shift: hi may be negative
      auto flush = [&] {
        for (std::size_t q = 0; q < kd; ++q) a[q] += static_cast<i128>(hi[q]) * unit + lo[q];
        std::fill(hi.begin(), hi.end(), 0);
        std::fill(lo.begin(), lo.end(), 0);
        pending = 0;
      };
#pragma omp for schedule(static)
      for (long long li = 0; li < static_cast<long long>(n); ++li) {
        const std::size_t i = static_cast<std::size_t>(li), o = static_cast<std::size_t>(labels[i]) * d;
        add_split_row(d, x + i * d, scale, s, w ? w[i] : 1, hi.data() + o, lo.data() + o);
        if (++pending == static_cast<std::size_t>(batch)) flush();
      }
      flush();
    } else {  // weights or values too large for 64-bit partial sums
#pragma omp for schedule(static)
      for (long long li = 0; li < static_cast<long long>(n); ++li) {
        const std::size_t i = static_cast<std::size_t>(li);
        const i128 wi = w ? w[i] : 1;
        i128* row = a.data() + static_cast<std::size_t>(labels[i]) * d;
        const float* xi = x + i * d;
        for (std::size_t j = 0; j < d; ++j) row[j] += wi * fixed(xi[j], scale);
      }
    }
  }
  for (const auto& a : part)
    if (!a.empty())  // a team smaller than omp_get_max_threads() (OMP_DYNAMIC) leaves copies unused
      for (std::size_t q = 0; q < kd; ++q) sums[q] += a[q];
}

namespace {

GlobalKMeans kmeans_over_ranks(Comm& comm, std::size_t n_local, std::size_t d, const float* x, const std::uint32_t* w,
                               const KMeansParams& p) {
  no_dynamic_teams();
  Shard s{comm, n_local, d, 0, 0, x, w, {}};
  const int ranks = comm.size();
  // Weighting is the job's choice, agreed here with the counts: a rank without segments may pass
  // null (an empty vector's data()). When it decided alone, it drew its k-means++ candidates
  // unweighted while the others drew weighted, and 5 ranks on 4 windows gave other labels than one
  // process.
  bool weighted = false;
  {
    std::vector<i128> c(static_cast<std::size_t>(ranks) + 1, 0);
    c[static_cast<std::size_t>(comm.rank())] = static_cast<i128>(n_local);
    c.back() = w ? 1 : 0;
    comm.sum(c.data(), c.size());
    for (int r = 0; r < ranks; ++r) {
      s.counts.push_back(static_cast<std::size_t>(c[static_cast<std::size_t>(r)]));
      if (r < comm.rank()) s.offset += s.counts.back();
      s.n += s.counts.back();
    }
    weighted = c.back() > 0;
  }
  if (weighted && !w && n_local > 0)
    throw Error(ErrorKind::InvalidArgument, "", "global k-means: this rank's segments have no weights, the other ranks' do");
  const std::size_t n = s.n;
  if (n == 0) throw Error(ErrorKind::InvalidArgument, "", "k-means needs at least one point");
  if (d == 0 || p.k <= 0) throw Error(ErrorKind::InvalidArgument, "", "k-means needs d >= 1 and k >= 1");
  GlobalKMeans best;
  best.n = n;
  best.k = static_cast<int>(std::min<std::size_t>(static_cast<std::size_t>(p.k), n));
  best.k_capped = static_cast<std::size_t>(p.k) > n;
  const int k = best.k;
  const int trials = km::seeding_trials(p.seeding_trials, k);
  const std::size_t ku = static_cast<std::size_t>(k);
  // Fixed-point scale for the centroid sums: as fine as 2^-40, as coarse as the largest |x| needs
  // so that w * x stays far inside 128 bits.
  double maxabs = 0;
  for (std::size_t i = 0; i < n_local * d; ++i) maxabs = std::max(maxabs, static_cast<double>(std::fabs(x[i])));
  comm.max(&maxabs, 1);
  if (!std::isfinite(maxabs)) throw Error(ErrorKind::InvalidArgument, "", "k-means points must be finite");
  const int e = maxabs > 0 ? static_cast<int>(std::ceil(std::log2(maxabs))) : 0;
  const double scale = std::ldexp(1.0, std::clamp(60 - e, 0, 40));
  double maxw = 1;
  if (w)
    for (std::size_t i = 0; i < n_local; ++i) maxw = std::max(maxw, static_cast<double>(w[i]));

  std::vector<float> xn(n_local);
  km::row_norms(n_local, d, x, xn.data());
  std::mt19937_64 master(p.seed);
  best.inertia = std::numeric_limits<double>::infinity();
  // One restart's state: centres, each point's label and distance, the sums of the job (acc) and of
  // this rank's points (mine), each laid out as sums (k d), counts, masses, the members' w |x|^2
  // (k each, on the inertia's grid), the points that changed cluster and the distances the bounds
  // left to compute (1 each).
  const std::size_t acc_size = ku * d + 3 * ku + 2;
  struct State {
    std::vector<float> c, mind, old;
    std::vector<std::int32_t> labels, prev;
    std::vector<i128> acc, mine;
  };
  auto make_state = [&] {
    State st;
    st.c.resize(ku * d);
    st.old.resize(ku * d);
    st.mind.resize(n_local);
    st.labels.resize(n_local);
    st.prev.resize(n_local);
    st.acc.resize(acc_size);
    st.mine.resize(acc_size);
    return st;
  };
  State main_state = make_state();
  std::vector<float>& c = main_state.c;
  const std::size_t sample = km::seeding_sample(n, ku);
  // Each point's w |x|^2 on the inertia's grid: the inertia of a clustering is
  // sum over clusters of Q - 2 c.S + M |c|^2, from sums every rank holds the same.
  std::vector<i128> q_fixed(n_local);
  {
    std::vector<double> q(n_local);
    km::row_norms_double(n_local, d, x, q.data());
    for (std::size_t i = 0; i < n_local; ++i) q_fixed[i] = fixed((w ? static_cast<double>(w[i]) : 1.0) * q[i], kInertiaScale);
  }
  // Point i joins (sign 1) or leaves (-1) cluster l in a rank's sums: the same integers as adding
  // all members up (add_fixed_point_sums).
  auto move_point = [&](std::vector<i128>& a, std::size_t i, std::size_t l, int sign) {
    i128* sum = a.data();
    const i128 wi = sign * static_cast<i128>(w ? w[i] : 1);
    const float* xi = x + i * d;
    for (std::size_t j = 0; j < d; ++j) sum[l * d + j] += wi * fixed(xi[j], scale);
    sum[ku * d + l] += sign;
    sum[ku * d + ku + l] += wi;
    sum[ku * d + 2 * ku + l] += sign * q_fixed[i];
  };
  auto inertia_of = [&](const State& st) {
    const i128* sum = st.acc.data();
    double in = 0;
    for (std::size_t l = 0; l < ku; ++l) {
      double cs = 0, cc = 0;
      for (std::size_t j = 0; j < d; ++j) {
        const double cj = st.c[l * d + j];
        cs += cj * (static_cast<double>(sum[l * d + j]) / scale);
        cc += cj * cj;
      }
      in += static_cast<double>(sum[ku * d + 2 * ku + l]) / kInertiaScale - 2.0 * cs +
            static_cast<double>(sum[ku * d + ku + l]) * cc;
    }
    return std::max(0.0, in);
  };
  // The rank's sums from scratch (the same integers as moving points one by one).
  auto rank_sums = [&](State& st) {
    std::fill(st.mine.begin(), st.mine.end(), 0);
    i128* sum = st.mine.data();
    add_fixed_point_sums(n_local, d, x, w, st.labels.data(), k, scale, maxabs, maxw, sum);
    for (std::size_t i = 0; i < n_local; ++i) {
      const std::size_t l = static_cast<std::size_t>(st.labels[i]);
      ++sum[ku * d + l];
      sum[ku * d + ku + l] += w ? w[i] : 1;
      sum[ku * d + 2 * ku + l] += q_fixed[i];
    }
  };
  // The first assignment: every point against every centre.
  auto first_assign = [&](Comm& cm, State& st, km::ElkanAssign& ea) {
    // Its double inertia unused: the exact one from the distances below.
    ea.full(st.c.data(), nullptr, st.labels.data(), st.mind.data());
    i128 in = 0;
    for (std::size_t i = 0; i < n_local; ++i) in += fixed((w ? static_cast<double>(w[i]) : 1.0) * st.mind[i], kInertiaScale);
    cm.sum(&in, 1);
    rank_sums(st);
    st.acc = st.mine;
    cm.sum(st.acc.data(), st.acc.size());
    return static_cast<double>(in) / kInertiaScale;
  };
  // The centres from the job's sums; an empty cluster first takes the point farthest from its
  // centre (lowest global index among equals), as kmeans() does; its owner sends it to every
  // rank. Returns whether one did.
  auto update = [&](Comm& cm, State& st, km::ElkanAssign& ea) {
    std::vector<float>& cen = st.c;
    std::vector<float>& mind = st.mind;
    std::vector<std::int32_t>& labels = st.labels;
    i128* sum = st.acc.data();
    i128* count = sum + ku * d;
    i128* mass = count + ku;
    bool reseeded = false;
    for (std::size_t l = 0; l < ku; ++l) {
      if (count[l] > 0) continue;
      if (!reseeded) ea.own_distances(cen.data(), labels.data(), mind.data());
      reseeded = true;
      std::size_t far = 0;
      for (std::size_t i = 1; i < n_local; ++i)
        if (mind[i] > mind[far]) far = i;
      double v[2] = {n_local ? static_cast<double>(mind[far]) : -1.0, 0};
      cm.max(v, 1);
      v[1] = n_local && static_cast<double>(mind[far]) == v[0] ? -static_cast<double>(s.offset + far) : -1e300;
      cm.max(v + 1, 1);
      const std::size_t g = static_cast<std::size_t>(-v[1]);
      const int own = s.owner(g);
      std::vector<float> row(d + 2);
      if (cm.rank() == own) {
        const std::size_t li = g - s.offset;
        std::copy(x + li * d, x + li * d + d, row.begin());
        row[d] = static_cast<float>(labels[li]);
        row[d + 1] = w ? static_cast<float>(w[li]) : 1.0f;
        move_point(st.mine, li, static_cast<std::size_t>(labels[li]), -1);
        move_point(st.mine, li, l, 1);
        labels[li] = static_cast<std::int32_t>(l);
        mind[li] = 0;
        ea.forget(li);
      }
      cm.bcast(row.data(), row.size() * 4, own);
      const std::size_t old = static_cast<std::size_t>(row[d]);
      const i128 wg = static_cast<i128>(row[d + 1]);
      for (std::size_t j = 0; j < d; ++j) {
        const i128 v2 = wg * fixed(row[j], scale);
        sum[old * d + j] -= v2;
        sum[l * d + j] = v2;
      }
      --count[old];
      mass[old] -= wg;
      count[l] = 1;
      mass[l] = wg;
    }
    for (std::size_t l = 0; l < ku; ++l) {
      if (count[l] == 0 || !(mass[l] > 0)) continue;  // the donor emptied by re-seeding keeps its old centre
      const double m = static_cast<double>(mass[l]);
      for (std::size_t j = 0; j < d; ++j) cen[l * d + j] = static_cast<float>(static_cast<double>(sum[l * d + j]) / scale / m);
    }
    return reseeded;
  };

  const std::uint64_t sent0 = comm.sent_bytes;
  int iterations_total = 0;
  const int runs = std::max(1, p.n_init);
  std::vector<std::uint64_t> run_seed(static_cast<std::size_t>(runs));
  for (std::uint64_t& r : run_seed) r = master();
  auto draw_sample = [&](std::mt19937_64& rng) {
    std::vector<std::size_t> idx(sample);
    if (sample < n) {
      // kmeans()'s partial Fisher-Yates, with the permuted prefix kept in a map (O(sample) memory).
      std::unordered_map<std::size_t, std::size_t> moved;
      auto at = [&](std::size_t i) {
        auto it = moved.find(i);
        return it == moved.end() ? i : it->second;
      };
      for (std::size_t i = 0; i < sample; ++i) {
        const std::size_t j = i + static_cast<std::size_t>(km::uniform01(rng) * (n - i)) % (n - i);
        const std::size_t a = at(i), b = at(j);
        moved[i] = b;
        moved[j] = a;
        idx[i] = b;
      }
    } else {
      for (std::size_t i = 0; i < n; ++i) idx[i] = i;
    }
    return idx;
  };
  // Every restart's seeds first (restart r at seeds[r k d]).
  std::vector<float> seeds(static_cast<std::size_t>(runs) * ku * d);
  // A restart's k-means++ on its sample (rows, their weights), as kmeans() seeds: rng continues
  // from the sample's draw.
  auto seed_on = [&](int run, std::mt19937_64& rng, const std::vector<float>& rows, const std::vector<float>& rw) {
    std::vector<float> rn(sample);
    km::row_norms(sample, d, rows.data(), rn.data());
    km::seed_kmeanspp(sample, d, rows.data(), rn.data(), weighted ? rw.data() : nullptr, k, trials, rng,
                      seeds.data() + static_cast<std::size_t>(run) * ku * d);
  };
  if (ranks == 1) {
    // One rank: the restarts' seedings side by side, as kmeans() does (there: why); no collective
    // is involved, so any thread may run it. The sample rows are the rank's own.
    auto seed_run = [&](int run) {
      std::mt19937_64 rng(run_seed[static_cast<std::size_t>(run)]);
      const std::vector<std::size_t> idx = draw_sample(rng);
      std::vector<float> rows(sample * d), rw(sample);
      for (std::size_t i = 0; i < sample; ++i) {
        std::copy(x + idx[i] * d, x + idx[i] * d + d, rows.begin() + static_cast<std::ptrdiff_t>(i * d));
        rw[i] = w ? static_cast<float>(w[idx[i]]) : 1.0f;
      }
      seed_on(run, rng, rows, rw);
    };
    if (sample >= n && runs > 1) {
      // Every point is the sample (draw_sample leaves the rng alone): the restarts in lockstep.
      std::vector<float> wf;
      if (weighted) wf.assign(w, w + n);
      km::seed_side_by_side(n, d, x, xn.data(), weighted ? wf.data() : nullptr, k, trials, run_seed, seeds.data());
    } else if (runs > 1 && omp_get_max_threads() > 1 && !omp_in_parallel()) {
#pragma omp parallel for schedule(dynamic, 1)
      for (int run = 0; run < runs; ++run) seed_run(run);
    } else {
      for (int run = 0; run < runs; ++run) seed_run(run);
    }
  } else {
    // Several ranks: restart r is seeded whole on rank r mod N — its sample gathered there alone,
    // kmeans()'s seeding run without a collective per centre — N restarts at a time, and each
    // round's seeds gathered onto every rank; a rank holds one restart's sample at a time. 160
    // CamVid frames, 2 ranks, 20 restarts: the global stage 0.80 -> 0.73 s (4 alternating pairs)
    // against every rank gathering every sample and sharing out each centre's candidate distances
    // (an all-gather per centre; its gathers took 0.06-0.08 s and its seeding 0.22 s).
    std::vector<std::size_t> seed_bytes(static_cast<std::size_t>(ranks));
    for (int first = 0; first < runs; first += ranks) {
      std::vector<float> rows, rw;
      std::mt19937_64 rng;
      int mine = -1;
      for (int q = 0; q < ranks && first + q < runs; ++q) {
        std::mt19937_64 r(run_seed[static_cast<std::size_t>(first + q)]);
        gather_sample(s, draw_sample(r), q, rows, rw);
        if (comm.rank() == q) {
          mine = first + q;
          rng = r;
        }
      }
      if (mine >= 0) seed_on(mine, rng, rows, rw);
      for (int q = 0; q < ranks; ++q) seed_bytes[static_cast<std::size_t>(q)] = first + q < runs ? ku * d * sizeof(float) : 0;
      comm.allgather_in_place(seeds.data() + static_cast<std::size_t>(first) * ku * d, seed_bytes);
    }
  }
  // Lloyd from a restart's seeds in st.c: its inertia and iterations. The assignments keep Elkan's
  // bounds (km::ElkanAssign, as kmeans()) where they take no more than the points and the job's
  // at most 64 MB (each thread running restarts keeps its own) — the choice made on the job's n,
  // so that every rank makes it alike and a point's labels do not depend on the ranks; the sums
  // move with the points that change cluster, and one collective per iteration gathers them with
  // the counts of such points and of the distances computed.
  const bool use_bounds = km::ElkanAssign::worth_bounds(n, d, ku) && n * ku <= (std::size_t{1} << 24);
  auto lloyd = [&](Comm& cm, State& st, km::ElkanAssign& ea) {
    double inertia = first_assign(cm, st, ea);
    km::BoundsBackoff backoff;  // judged on the job's counts: every rank takes the same turns
    int it = 0;
    for (; it < p.max_iter; ++it) {
      st.old = st.c;
      const bool reseeded = update(cm, st, ea);
      st.prev = st.labels;
      const bool full = backoff.full_next();
      const std::size_t computed = ea.reassign(st.old.data(), st.c.data(), st.labels.data(), full);
      std::size_t moved = 0;
      for (std::size_t i = 0; i < n_local; ++i) moved += st.labels[i] != st.prev[i];
      // One by one a point costs ~4x its share of add_fixed_point_sums' vectorised pass.
      if (moved * 8 > n_local) {
        rank_sums(st);
      } else {
        for (std::size_t i = 0; i < n_local; ++i) {
          if (st.labels[i] == st.prev[i]) continue;
          move_point(st.mine, i, static_cast<std::size_t>(st.prev[i]), -1);
          move_point(st.mine, i, static_cast<std::size_t>(st.labels[i]), 1);
        }
      }
      st.mine[acc_size - 2] = static_cast<i128>(moved);
      st.mine[acc_size - 1] = static_cast<i128>(computed);
      st.acc = st.mine;
      cm.sum(st.acc.data(), st.acc.size());
      backoff.after(full, static_cast<std::size_t>(st.acc[acc_size - 1]), n, ku);
      const double next = inertia_of(st);
      const double change = std::abs(inertia - next) / std::max(next, 1e-30);
      inertia = next;
      if ((st.acc[acc_size - 2] == 0 && !reseeded) || change < p.tol) {
        ++it;
        break;
      }
    }
    return std::make_pair(inertia, it);
  };
  auto seeds_of = [&](int run, std::vector<float>& out) {
    std::copy(seeds.begin() + static_cast<std::ptrdiff_t>(static_cast<std::size_t>(run) * ku * d),
              seeds.begin() + static_cast<std::ptrdiff_t>(static_cast<std::size_t>(run + 1) * ku * d), out.begin());
  };
  if (ranks == 1 && runs > 1 && omp_get_max_threads() > 1 && !omp_in_parallel()) {
    // One rank: whole restarts side by side, one per thread, each thread keeping its best (lowest
    // inertia, then lowest restart, the sequential loop's choice). A Lloyd iteration over a few
    // thousand segments forked twice (~0.1 ms of work each); beside another process each fork
    // waited milliseconds (see kmeans()). With one rank the collectives are identities, so the
    // restarts run on a Comm of their own (no MPI call leaves a worker thread).
    struct Best {
      double inertia = std::numeric_limits<double>::infinity();
      int run = -1, iterations = 0;
      State st;
    };
    std::vector<Best> bests(static_cast<std::size_t>(omp_get_max_threads()));
#pragma omp parallel
    {
      Comm solo;
      Best& mine = bests[static_cast<std::size_t>(omp_get_thread_num())];
      State st = make_state();
      km::ElkanAssign ea(n_local, d, ku, x, xn.data(), use_bounds);
#pragma omp for schedule(dynamic, 1) reduction(+ : iterations_total)
      for (int run = 0; run < runs; ++run) {
        seeds_of(run, st.c);
        const auto [inertia, it] = lloyd(solo, st, ea);
        iterations_total += it;
        if (inertia < mine.inertia || (inertia == mine.inertia && run < mine.run)) {
          mine.inertia = inertia;
          mine.run = run;
          mine.iterations = it;
          std::swap(mine.st, st);
          if (st.c.empty()) st = make_state();
        }
      }
    }
    const Best* win = nullptr;
    for (const Best& b : bests)
      if (b.run >= 0 && (!win || b.inertia < win->inertia || (b.inertia == win->inertia && b.run < win->run))) win = &b;
    best.inertia = win->inertia;
    best.iterations = win->iterations;
    best.centroids = win->st.c;
    best.labels = win->st.labels;
  } else {
    km::ElkanAssign ea(n_local, d, ku, x, xn.data(), use_bounds);
    for (int run = 0; run < runs; ++run) {
      seeds_of(run, c);
      const auto [inertia, it] = lloyd(comm, main_state, ea);
      iterations_total += it;
      if (inertia < best.inertia) {
        best.inertia = inertia;
        best.iterations = it;
        best.centroids = c;
        best.labels = main_state.labels;
      }
    }
  }
  best.bytes_per_iteration = iterations_total ? (comm.sent_bytes - sent0) / static_cast<std::uint64_t>(iterations_total) : 0;
  return best;
}

}  // namespace

// Every Lloyd iteration ends in one allreduce, so it lasts as long as the rank with the most
// segments takes to assign them: the ranks' shares are their windows' merged segments, not equal
// (160 CamVid frames on 2 ranks: 4384 and 3990 at window 100; at window 40 the rank with fewer
// waited 0.14 s over 393 iterations). Where the shares differ by more than 1/64 of the mean, the
// rows move first to equal contiguous shares in the same global order, and their
// labels come back to their owners after; the result is that of the rows where they were (the
// clustering depends only on the global order). A rank then holds its segments and its new share,
// never all of them.
GlobalKMeans global_kmeans(Comm& comm, std::size_t n_local, std::size_t d, const float* x, const std::uint32_t* w,
                           const KMeansParams& p) {
  const std::size_t ranks = static_cast<std::size_t>(comm.size()), me = static_cast<std::size_t>(comm.rank());
  if (ranks == 1) return kmeans_over_ranks(comm, n_local, d, x, w, p);
  std::vector<i128> c(ranks + 1, 0);
  c[me] = static_cast<i128>(n_local);
  c[ranks] = w ? 1 : 0;
  comm.sum(c.data(), c.size());
  std::vector<std::size_t> from(ranks + 1, 0), to(ranks + 1, 0);
  for (std::size_t r = 0; r < ranks; ++r) from[r + 1] = from[r] + static_cast<std::size_t>(c[r]);
  const std::size_t n = from[ranks];
  for (std::size_t r = 0; r <= ranks; ++r) to[r] = static_cast<std::size_t>(static_cast<i128>(n) * static_cast<i128>(r) / static_cast<i128>(ranks));
  const bool weighted = c[ranks] > 0;
  std::size_t worst = 0;
  for (std::size_t r = 0; r < ranks; ++r) {
    const std::size_t a = from[r + 1] - from[r], b = to[r + 1] - to[r];
    worst = std::max(worst, a > b ? a - b : b - a);
  }
  if (worst * 64 <= n / ranks) return kmeans_over_ranks(comm, n_local, d, x, w, p);
  if (weighted && !w && n_local > 0)
    throw Error(ErrorKind::InvalidArgument, "", "global k-means: this rank's segments have no weights, the other ranks' do");
  // Rows [lo, hi) of the global order that rank a held and rank b takes.
  auto part = [&](std::size_t a, std::size_t b, std::size_t& lo, std::size_t& hi) {
    lo = std::max(from[a], to[b]);
    hi = std::min(from[a + 1], to[b + 1]);
    if (hi < lo) hi = lo;
  };
  // The rows each rank sends (this one's kept rows included) are contiguous and in rank order, in
  // the global order on both sides: the rows and weights go straight from the caller's arrays into
  // the new share's, and its labels come back the same way into the own rows' order.
  std::vector<std::size_t> send_n(ranks, 0), recv_n(ranks, 0);
  for (std::size_t q = 0; q < ranks; ++q) {
    std::size_t lo, hi;
    part(me, q, lo, hi);
    send_n[q] = hi - lo;
    part(q, me, lo, hi);
    recv_n[q] = hi - lo;
  }
  const std::size_t n_new = to[me + 1] - to[me];
  std::vector<float> nx(n_new * d);
  std::vector<std::uint32_t> nw(weighted ? n_new : 0);
  comm.alltoallv(x, send_n, nx.data(), recv_n, d * sizeof(float));
  if (weighted) comm.alltoallv(w, send_n, nw.data(), recv_n, sizeof(std::uint32_t));
  GlobalKMeans g = kmeans_over_ranks(comm, n_new, d, nx.data(), weighted ? nw.data() : nullptr, p);
  std::vector<float>().swap(nx);
  std::vector<std::int32_t> labels(n_local);
  comm.alltoallv(g.labels.data(), recv_n, labels.data(), send_n, sizeof(std::int32_t));
  g.labels = std::move(labels);
  return g;
}

}  // namespace frontier_seg

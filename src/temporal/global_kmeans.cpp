#include "temporal/global_kmeans.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <unordered_map>

#include <omp.h>

#include "clustering/kmeans_parts.hpp"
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

// w * round(x * scale) split as w * hi * 2^s + w * lo (0 <= lo < 2^s) into two 64-bit sums per
// entry, which AVX-512 multiplies and adds 8 lanes at a time (vpmullq); the 128-bit sums take them
// before they could overflow. The centroid sums of 5000 segments x 448 into 50 clusters: 2.0 ms
// per Lloyd iteration with one 128-bit multiply-add per entry, 0.6 ms this way.
__attribute__((target_clones("arch=x86-64-v4", "default"))) void add_split_row(std::size_t d, const float* x, double scale, int s,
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

GlobalKMeans kmeans_on_rows(Comm& comm, std::size_t n_local, std::size_t d, const float* x, const std::uint32_t* w,
                            const KMeansParams& p) {
  Shard s{comm, n_local, d, 0, 0, x, w, {}};
  const int ranks = comm.size();
  {
    std::vector<i128> c(static_cast<std::size_t>(ranks), 0);
    c[static_cast<std::size_t>(comm.rank())] = static_cast<i128>(n_local);
    comm.sum(c.data(), c.size());
    for (int r = 0; r < ranks; ++r) {
      s.counts.push_back(static_cast<std::size_t>(c[static_cast<std::size_t>(r)]));
      if (r < comm.rank()) s.offset += s.counts.back();
      s.n += s.counts.back();
    }
  }
  const std::size_t n = s.n;
  if (n == 0) throw Error(ErrorKind::InvalidArgument, "", "k-means needs at least one point");
  if (d == 0 || p.k <= 0) throw Error(ErrorKind::InvalidArgument, "", "k-means needs d >= 1 and k >= 1");
  GlobalKMeans best;
  best.n = n;
  best.k = static_cast<int>(std::min<std::size_t>(static_cast<std::size_t>(p.k), n));
  best.k_capped = static_cast<std::size_t>(p.k) > n;
  const int k = best.k;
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

  std::vector<float> xn(n_local), wf;
  km::row_norms(n_local, d, x, xn.data());
  if (w) wf.assign(w, w + n_local);
  std::mt19937_64 master(p.seed);
  best.inertia = std::numeric_limits<double>::infinity();
  // One restart's state: centres, each point's label and distance, the sums (sums, counts, masses).
  struct State {
    std::vector<float> c, mind;
    std::vector<std::int32_t> labels, prev;
    std::vector<i128> acc;
  };
  auto make_state = [&] {
    State st;
    st.c.resize(ku * d);
    st.mind.resize(n_local);
    st.labels.resize(n_local);
    st.prev.resize(n_local);
    st.acc.resize(ku * d + 2 * ku);
    return st;
  };
  State main_state = make_state();
  std::vector<float>& c = main_state.c;
  const std::size_t sample = km::seeding_sample(n, ku);

  auto assign = [&](Comm& cm, State& st) {
    std::vector<float>& cen = st.c;
    std::vector<float>& mind = st.mind;
    std::vector<std::int32_t>& labels = st.labels;
    km::assign(n_local, d, x, xn.data(), w ? wf.data() : nullptr, k, cen.data(), labels.data(), mind.data());
    i128 in = 0;
    for (std::size_t i = 0; i < n_local; ++i) in += fixed((w ? static_cast<double>(w[i]) : 1.0) * mind[i], kInertiaScale);
    cm.sum(&in, 1);
    return static_cast<double>(in) / kInertiaScale;
  };
  auto update = [&](Comm& cm, State& st) {
    std::vector<float>& cen = st.c;
    std::vector<float>& mind = st.mind;
    std::vector<std::int32_t>& labels = st.labels;
    std::vector<i128>& acc = st.acc;
    std::fill(acc.begin(), acc.end(), 0);
    i128* sum = acc.data();
    i128* count = sum + ku * d;
    i128* mass = count + ku;
    add_fixed_point_sums(n_local, d, x, w, labels.data(), k, scale, maxabs, maxw, sum);
    for (std::size_t i = 0; i < n_local; ++i) {
      ++count[labels[i]];
      mass[labels[i]] += w ? w[i] : 1;
    }
    cm.sum(acc.data(), acc.size());
    // An empty cluster takes the point farthest from its centre (lowest global index among
    // equals), as kmeans() does; its owner sends it to every rank.
    for (std::size_t l = 0; l < ku; ++l) {
      if (count[l] > 0) continue;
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
        labels[li] = static_cast<std::int32_t>(l);
        mind[li] = 0;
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
  // Every restart's seeding first. One rank: side by side, as kmeans() does (there: why); no
  // collective is involved, so any thread may run it. The sample rows are the rank's own.
  std::vector<float> seeds(static_cast<std::size_t>(runs) * ku * d);
  auto seed_on = [&](int run, std::mt19937_64& rng, const float* rows, const float* rw) {
    std::vector<float> rn(sample);
    km::row_norms(sample, d, rows, rn.data());
    km::seed_kmeanspp(sample, d, rows, rn.data(), w ? rw : nullptr, k, rng, seeds.data() + static_cast<std::size_t>(run) * ku * d, nullptr);
  };
  if (ranks == 1) {
    auto seed_run = [&](int run) {
      std::mt19937_64 rng(run_seed[static_cast<std::size_t>(run)]);
      const std::vector<std::size_t> idx = draw_sample(rng);
      std::vector<float> rows(sample * d), rw(sample);
      for (std::size_t i = 0; i < sample; ++i) {
        std::copy(x + idx[i] * d, x + idx[i] * d + d, rows.begin() + static_cast<std::ptrdiff_t>(i * d));
        rw[i] = w ? static_cast<float>(w[idx[i]]) : 1.0f;
      }
      seed_on(run, rng, rows.data(), rw.data());
    };
    if (runs > 1 && omp_get_max_threads() > 1 && !omp_in_parallel()) {
#pragma omp parallel for schedule(dynamic, 1)
      for (int run = 0; run < runs; ++run) seed_run(run);
    } else {
      for (int run = 0; run < runs; ++run) seed_run(run);
    }
  } else {
    // Several ranks: rank q seeds the restarts [block(q), block(q + 1)) alone, on its sample
    // gathered from the rows' owners, and the seeds are then gathered everywhere. A restart's
    // seeding does exactly what one rank does (a row's distances do not depend on the other rows),
    // so the seeds do not depend on N. Before, every rank took part in every restart's seeding
    // (1/N of the distances, gathered after each candidate draw): 50 synchronisations and every
    // sample row to every rank per restart, and 0.40 s of seeding on each of 2 ranks at 160 CamVid
    // frames against ~0.22 s on one.
    auto block = [&](std::size_t q) { return static_cast<int>(static_cast<std::size_t>(runs) * q / static_cast<std::size_t>(ranks)); };
    int rounds = 0;
    for (std::size_t q = 0; q < static_cast<std::size_t>(ranks); ++q) rounds = std::max(rounds, block(q + 1) - block(q));
    const std::size_t me = static_cast<std::size_t>(comm.rank()), row = d + 1;
    for (int t = 0; t < rounds; ++t) {
      // One exchange per round: every rank sends each seeding rank that rank's sample rows it owns.
      std::vector<std::size_t> send_bytes(static_cast<std::size_t>(ranks), 0), recv_bytes(send_bytes.size(), 0);
      std::vector<float> send;
      std::vector<std::size_t> my_idx;
      std::mt19937_64 my_rng;
      int my_run = -1;
      for (std::size_t q = 0; q < static_cast<std::size_t>(ranks); ++q) {
        const int run = block(q) + t;
        if (run >= block(q + 1)) continue;
        std::mt19937_64 rng(run_seed[static_cast<std::size_t>(run)]);
        std::vector<std::size_t> idx = draw_sample(rng);
        std::size_t rows = 0;
        for (std::size_t g : idx) {
          if (g < s.offset || g >= s.offset + n_local) continue;
          const std::size_t li = g - s.offset;
          send.insert(send.end(), x + li * d, x + (li + 1) * d);
          send.push_back(w ? static_cast<float>(w[li]) : 1.0f);
          ++rows;
        }
        send_bytes[q] = rows * row * sizeof(float);
        if (q == me) {
          my_idx = std::move(idx);
          my_rng = rng;
          my_run = run;
        }
      }
      std::vector<std::vector<std::size_t>> pos(static_cast<std::size_t>(ranks));  // my sample's positions by owner
      for (std::size_t i = 0; i < my_idx.size(); ++i) pos[static_cast<std::size_t>(s.owner(my_idx[i]))].push_back(i);
      std::size_t recv_rows = 0;
      for (std::size_t r = 0; r < pos.size(); ++r) {
        recv_bytes[r] = pos[r].size() * row * sizeof(float);
        recv_rows += pos[r].size();
      }
      std::vector<float> recv(recv_rows * row);
      comm.alltoallv(send.data(), send_bytes, recv.data(), recv_bytes);
      if (my_run < 0) continue;
      std::vector<float> rows(sample * d), rw(sample);
      const float* src = recv.data();
      for (const auto& ps : pos)
        for (std::size_t i : ps) {
          std::copy(src, src + d, rows.begin() + static_cast<std::ptrdiff_t>(i * d));
          rw[i] = src[d];
          src += row;
        }
      seed_on(my_run, my_rng, rows.data(), rw.data());
    }
    std::vector<std::size_t> bytes(static_cast<std::size_t>(ranks));
    for (std::size_t q = 0; q < bytes.size(); ++q) bytes[q] = static_cast<std::size_t>(block(q + 1) - block(q)) * ku * d * sizeof(float);
    comm.allgather_in_place(seeds.data(), bytes);
  }
  // Lloyd from a restart's seeds in st.c: its inertia and iterations.
  auto lloyd = [&](Comm& cm, State& st) {
    double inertia = assign(cm, st);
    int it = 0;
    for (; it < p.max_iter; ++it) {
      st.prev = st.labels;
      update(cm, st);
      const double next = assign(cm, st);
      i128 changed = st.prev != st.labels ? 1 : 0;
      cm.sum(&changed, 1);
      const double change = std::abs(inertia - next) / std::max(next, 1e-30);
      inertia = next;
      if (changed == 0 || change < p.tol) {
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
#pragma omp for schedule(dynamic, 1) reduction(+ : iterations_total)
      for (int run = 0; run < runs; ++run) {
        seeds_of(run, st.c);
        const auto [inertia, it] = lloyd(solo, st);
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
    for (int run = 0; run < runs; ++run) {
      seeds_of(run, c);
      const auto [inertia, it] = lloyd(comm, main_state);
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

GlobalKMeans global_kmeans(Comm& comm, std::size_t n_local, std::size_t d, const float* x, const std::uint32_t* w,
                           const KMeansParams& p) {
  no_dynamic_teams();
  const std::size_t ranks = static_cast<std::size_t>(comm.size()), me = static_cast<std::size_t>(comm.rank());
  if (ranks == 1) return kmeans_on_rows(comm, n_local, d, x, w, p);
  // Every Lloyd iteration waits for the rank with the most rows, and the rows follow the windows:
  // 160 frames at window 100 put 100 frames' segments on rank 0 and 60 on rank 1, so the global
  // stage took 1.14 s on each of 2 ranks against 1.69 s on one. So the rows are first moved to
  // equal contiguous shares of the global order (the sums are exact integers and the sample is
  // drawn by global index, so the labels do not depend on who holds a row, as they do not depend
  // on N), and the labels travel back to the rows' owners afterwards.
  std::vector<std::uint64_t> counts(ranks, 0);
  counts[me] = n_local;
  comm.allgather_in_place(counts.data(), std::vector<std::size_t>(ranks, sizeof(std::uint64_t)));
  std::vector<std::size_t> first(ranks + 1, 0);  // the current owners' global ranges
  for (std::size_t r = 0; r < ranks; ++r) first[r + 1] = first[r] + counts[r];
  const std::size_t n = first[ranks];
  auto share = [&](std::size_t r) { return n * r / ranks; };  // the balanced ranges
  bool balanced = true;
  for (std::size_t r = 0; r < ranks; ++r) balanced = balanced && first[r] == share(r);
  if (balanced) return kmeans_on_rows(comm, n_local, d, x, w, p);
  auto overlap = [](std::size_t a0, std::size_t a1, std::size_t b0, std::size_t b1) {
    return std::max(a0, b0) < std::min(a1, b1) ? std::min(a1, b1) - std::max(a0, b0) : std::size_t{0};
  };
  // A row travels as its d floats and its weight's bits.
  const std::size_t row = (d + 1) * sizeof(float);
  std::vector<std::size_t> out_rows(ranks), in_rows(ranks), out_bytes(ranks), in_bytes(ranks);
  for (std::size_t r = 0; r < ranks; ++r) {
    out_rows[r] = overlap(first[me], first[me + 1], share(r), share(r + 1));
    in_rows[r] = overlap(first[r], first[r + 1], share(me), share(me + 1));
    out_bytes[r] = out_rows[r] * row;
    in_bytes[r] = in_rows[r] * row;
  }
  const std::size_t m = share(me + 1) - share(me);
  std::vector<float> mine(m * (d + 1));
  {
    std::vector<float> packed(n_local * (d + 1));
    for (std::size_t i = 0; i < n_local; ++i) {
      std::copy(x + i * d, x + (i + 1) * d, packed.begin() + static_cast<std::ptrdiff_t>(i * (d + 1)));
      const std::uint32_t wi = w ? w[i] : 1u;
      std::memcpy(&packed[i * (d + 1) + d], &wi, sizeof wi);
    }
    comm.alltoallv(packed.data(), out_bytes, mine.data(), in_bytes);
  }
  // Unpacked in place: row i's d floats move down to i * d, ahead of what is still to be read.
  std::vector<std::uint32_t> mine_w(m);
  for (std::size_t i = 0; i < m; ++i) {
    std::memcpy(&mine_w[i], &mine[i * (d + 1) + d], sizeof(std::uint32_t));
    std::memmove(mine.data() + i * d, mine.data() + i * (d + 1), d * sizeof(float));
  }
  mine.resize(m * d);
  mine.shrink_to_fit();
  static const std::uint32_t no_rows = 0;  // weighted with no rows: still not null (see the header)
  GlobalKMeans g = kmeans_on_rows(comm, m, d, mine.data(), !w ? nullptr : m ? mine_w.data() : &no_rows, p);
  mine = {};
  std::vector<std::int32_t> labels(n_local);
  std::vector<std::size_t> back_out(ranks), back_in(ranks);
  for (std::size_t r = 0; r < ranks; ++r) {
    back_out[r] = in_rows[r] * sizeof(std::int32_t);
    back_in[r] = out_rows[r] * sizeof(std::int32_t);
  }
  comm.alltoallv(g.labels.data(), back_out, labels.data(), back_in);
  g.labels = std::move(labels);
  return g;
}

}  // namespace frontier_seg

// How `mpirun -np N segment` splits a sequence over ranks (temporal/shard), and its MPI set-up (temporal/comm).
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <random>
#include <thread>
#include <vector>

#ifdef __linux__
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/socket.h>
#include <unistd.h>
#endif

#include "frontier_seg/error.hpp"
#include "temporal/comm.hpp"
#include "temporal/shard.hpp"
#include "temporal/steal.hpp"
#include "test_util.hpp"

using namespace frontier_seg;

namespace {

// A rank's cost as the split defines it, counted frame by frame: one per frame of its block, share
// per frame of each window whose first frame lies in it.
double block_cost(std::size_t b, std::size_t e, std::size_t total, std::size_t w, double share) {
  double c = 0;
  for (std::size_t i = b; i < e; ++i) c += 1 + (i % w == 0 ? share * static_cast<double>(std::min(w, total - i)) : 0);
  return c;
}

// The least possible largest block cost, over every placement of the boundaries.
double best_max_cost(std::size_t total, std::size_t w, int ranks, double share, std::size_t from = 0) {
  if (ranks == 1) return block_cost(from, total, total, w, share);
  double best = 1e300;
  for (std::size_t e = from; e <= total; ++e)
    best = std::min(best, std::max(block_cost(from, e, total, w, share), best_max_cost(total, w, ranks - 1, share, e)));
  return best;
}

}  // namespace

TEST(Shard, TheLongerWindowsOwnerComputesFewerFrames) {
  // 160 frames, windows of 100 and 60: rank 0 clusters 100 frames, so it computes 74, not 80.
  EXPECT_EQ(balanced_bounds(160, 100, 2, 0.30), (std::vector<std::size_t>{0, 74, 160}));
  // Without clustering cost (or with windows that split evenly) the blocks are equal.
  EXPECT_EQ(balanced_bounds(160, 1, 2, 0.0), (std::vector<std::size_t>{0, 80, 160}));
  EXPECT_EQ(balanced_bounds(160, 40, 2, 0.30), (std::vector<std::size_t>{0, 80, 160}));
}

TEST(Shard, BlocksAreWithinOneFrameAndOneWindowOfTheBestSplit) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 300; ++trial) {
    const std::size_t total = 1 + rng() % 24, w = 1 + rng() % 9;
    const int ranks = 2 + static_cast<int>(rng() % 3);
    const double share = (rng() % 5) * 0.15;
    const auto b = balanced_bounds(total, w, ranks, share);
    ASSERT_EQ(b.size(), static_cast<std::size_t>(ranks) + 1);
    ASSERT_EQ(b.front(), 0u);
    ASSERT_EQ(b.back(), total);
    ASSERT_TRUE(std::is_sorted(b.begin(), b.end()));
    double worst = 0;
    for (int r = 0; r < ranks; ++r) worst = std::max(worst, block_cost(b[r], b[r + 1], total, w, share));
    EXPECT_LE(worst, best_max_cost(total, w, ranks, share) + 1 + share * static_cast<double>(w) + 1e-9)
        << "total " << total << " w " << w << " ranks " << ranks << " share " << share;
  }
}

TEST(Shard, EveryWindowHasOneOwnerAndEveryFrameOneProducer) {
  std::mt19937 rng(11);
  for (int trial = 0; trial < 300; ++trial) {
    const std::size_t total = 1 + rng() % 200, w = 1 + rng() % 50;
    const int ranks = 2 + static_cast<int>(rng() % 5);
    const double share = (rng() % 4) * 0.1;
    std::vector<int> owner(total, -1), producer(total, -1);
    for (int r = 0; r < ranks; ++r) {
      const Shard s = make_shard(total, w, r, ranks, share);
      const std::size_t end = std::min(s.end, total), end_frame = std::min(s.end_frame, total);
      for (std::size_t i = s.begin; i < end; ++i) {
        ASSERT_EQ(producer[i], -1);
        producer[i] = r;
        ASSERT_EQ(s.producer(i), r);
      }
      for (std::size_t i = s.first_frame; i < end_frame; ++i) {
        ASSERT_EQ(owner[i], -1);
        owner[i] = r;
      }
      // Owned windows are whole windows, starting inside this rank's block.
      for (int win = s.first_window; win < std::min<int>(s.end_window, static_cast<int>((total + w - 1) / w)); ++win) {
        const std::size_t f0 = static_cast<std::size_t>(win) * w;
        ASSERT_GE(f0, s.begin);
        ASSERT_LT(f0, end);
      }
    }
    for (std::size_t i = 0; i < total; ++i) {
      ASSERT_NE(owner[i], -1) << "frame " << i << " has no window owner";
      ASSERT_NE(producer[i], -1) << "frame " << i << " is computed by no rank";
      ASSERT_GE(owner[i], 0);
      ASSERT_LE(owner[i], producer[i]);  // hand-over goes to an earlier rank only
    }
  }
}

namespace {

// One thief, one victim, simulated with exact paces. The victim computes frames 0, 1, ... of its
// run of n at sv seconds each (claiming each as it starts it), then `after` frames of k-means; the
// thief is free from t_free, steals from the top by worth_stealing(), then has `own_left` frames of
// its own. Returns the makespan.
double simulate(std::size_t n, double sv, double after, double t_free, double st, double own_left) {
  double now = t_free;
  std::size_t stop = n;
  for (;;) {
    const std::size_t done = std::min<std::size_t>(n, static_cast<std::size_t>(std::floor(now / sv)));
    Pace p;
    p.at = static_cast<double>(done) * sv;
    p.next = done;
    p.spf = sv;
    p.after = after;
    const std::size_t claimed = std::min(n, done + 1);  // the victim has started frame `done`
    if (stop == 0 || stop - 1 < claimed || !worth_stealing(p, stop, now, own_left, st)) break;
    --stop;
    now += st;
  }
  // The victim's k-means waits for the last frame taken from it.
  return std::max(std::max(static_cast<double>(stop) * sv, stop < n ? now : 0.0) + after * sv, now + own_left * st);
}

// The best the thief could have done knowing both speeds: it takes frames s..n-1 from the top, and
// can take frame s only where it gets there before the victim does.
double best_makespan(std::size_t n, double sv, double after, double t_free, double st, double own_left) {
  double best = 1e300;
  for (std::size_t s = 0; s <= n; ++s) {
    const double thief_at_s = t_free + static_cast<double>(n - s - (s < n)) * st;
    if (s < n && thief_at_s >= static_cast<double>(s) * sv) continue;
    const double delivered = t_free + static_cast<double>(n - s) * st;
    best = std::min(best, std::max(std::max(static_cast<double>(s) * sv, s < n ? delivered : 0.0) + after * sv, delivered + own_left * st));
  }
  return best;
}

}  // namespace

TEST(Steal, BalancesASlowerNeighbourWithinAFrameOfTheBest) {
  // 160 frames at window 100 on 2 ranks (rank 1 computes frames 74-99 first, then its own 60 and
  // their k-means: 78 frames of work), with either side up to 40 % slower; and a thief that is
  // done with everything, facing victims of every pace.
  for (double slow : {1.0, 1.1, 1.25, 1.4}) {
    SCOPED_TRACE(slow);
    const double a = simulate(74, slow, 30, 26, 1.0, 78), b = best_makespan(74, slow, 30, 26, 1.0, 78);
    EXPECT_LE(a, b + slow + 1.25);
    if (slow > 1.1) {
      EXPECT_LT(a, std::max((74 + 30) * slow, 26.0 + 78) - 5) << "stealing must pay off";
    }
    const double c = simulate(86, slow, 18, 104, 1.0, 0), d = best_makespan(86, slow, 18, 104, 1.0, 0);
    EXPECT_LE(c, d + slow + 1.25);
    for (double t_free : {10.0, 40.0, 70.0}) {
      const double e = simulate(100, slow, 10, t_free, 0.8, 5), f = best_makespan(100, slow, 10, t_free, 0.8, 5);
      EXPECT_LE(e, f + slow + 1.25 * 0.8) << t_free;
    }
    // Window 40: both ranks end their runs with a window's k-means (12 frames' work); the thief
    // looks before its own. Taking frames must never make the job end later.
    const double g = simulate(80, slow, 12, 80, 1.0, 12), h = best_makespan(80, slow, 12, 80, 1.0, 12);
    EXPECT_LE(g, h + slow + 1.25);
    EXPECT_LE(g, std::max((80 + 12) * slow, 80.0 + 12) + 1e-9);
  }
  // Equal speeds on the split made for them: nothing moves.
  Pace p;
  p.at = 26;
  p.next = 26;
  p.spf = 1;
  p.after = 30;
  EXPECT_FALSE(worth_stealing(p, 74, 26, 78, 1));
  p.spf = 0;  // no pace measured yet
  EXPECT_FALSE(worth_stealing(p, 74, 0, 0, 1));
}

TEST(Steal, EveryFrameIsClaimedOnceAndPacesRoundTrip) {
  fst::TempDir t;
  const StealBoard board(t.path());
  // Two claimers from either end of 2000 frames, as a victim and a thief, then both over all.
  constexpr std::size_t n = 2000;
  std::vector<std::atomic<int>> owner(n);
  for (auto& o : owner) o = -1;
  auto run = [&](int who, bool down) {
    for (std::size_t k = 0; k < n; ++k) {
      const std::size_t i = down ? n - 1 - k : k;
      if (board.claim(i)) {
        int expected = -1;
        EXPECT_TRUE(owner[i].compare_exchange_strong(expected, who)) << i;
      }
    }
  };
  std::thread a(run, 0, false), b(run, 1, true), c(run, 2, false);
  a.join();
  b.join();
  c.join();
  std::size_t by[3] = {0, 0, 0};
  for (std::size_t i = 0; i < n; ++i) {
    ASSERT_GE(owner[i].load(), 0) << i;
    EXPECT_TRUE(board.claimed(i));
    ++by[owner[i].load()];
  }
  EXPECT_EQ(by[0] + by[1] + by[2], n);
  EXPECT_FALSE(board.claimed(n));

  Pace p;
  EXPECT_FALSE(board.read(3, p));
  board.publish(3, {1797000000.25, 41, 0.0625, 12.5});
  ASSERT_TRUE(board.read(3, p));
  EXPECT_DOUBLE_EQ(p.at, 1797000000.25);
  EXPECT_EQ(p.next, 41u);
  EXPECT_DOUBLE_EQ(p.spf, 0.0625);
  EXPECT_DOUBLE_EQ(p.after, 12.5);
  EXPECT_THROW(StealBoard(t / "missing/folder").claim(0), Error);
}

#ifdef __linux__
// comm_init's fix for MPI_Finalize's 40 ms (Nagle behind the PMIx server's delayed ACK): every
// TCP socket of the process connected to a loopback address gets TCP_NODELAY; others stay as
// they were.
TEST(Comm, LoopbackTcpSocketsGetNoDelay) {
  const int server = ::socket(AF_INET, SOCK_STREAM, 0);
  ASSERT_GE(server, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::bind(server, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
  ASSERT_EQ(::listen(server, 1), 0);
  socklen_t len = sizeof a;
  ASSERT_EQ(::getsockname(server, reinterpret_cast<sockaddr*>(&a), &len), 0);
  const int client = ::socket(AF_INET, SOCK_STREAM, 0);
  ASSERT_EQ(::connect(client, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
  const int accepted = ::accept(server, nullptr, nullptr);
  ASSERT_GE(accepted, 0);
  const int unconnected = ::socket(AF_INET, SOCK_STREAM, 0);
  int pair[2];
  ASSERT_EQ(::socketpair(AF_UNIX, SOCK_STREAM, 0, pair), 0);
  auto nodelay = [](int fd) {
    int v = -1;
    socklen_t l = sizeof v;
    EXPECT_EQ(::getsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &v, &l), 0);
    return v;
  };
  EXPECT_EQ(nodelay(client), 0);  // Linux's default: Nagle on
  no_delay_on_loopback_sockets();
  EXPECT_NE(nodelay(client), 0);
  EXPECT_NE(nodelay(accepted), 0);  // its peer is loopback too
  EXPECT_EQ(nodelay(unconnected), 0);
  // The connection still carries bytes both ways.
  ASSERT_EQ(::write(client, "ping", 4), 4);
  char buf[4] = {};
  ASSERT_EQ(::read(accepted, buf, 4), 4);
  EXPECT_EQ(std::string(buf, 4), "ping");
  for (int fd : {client, accepted, server, unconnected, pair[0], pair[1]}) ::close(fd);
}
#endif

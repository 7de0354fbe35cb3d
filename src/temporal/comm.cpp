// MPI behind Comm (built when CMake finds MPI: FS_HAVE_MPI).
#include <algorithm>
#include <climits>
#include <cstdlib>
#include <cstring>
#include <stdexcept>

#include "temporal/comm.hpp"

#ifdef __linux__
#include <dirent.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/socket.h>
#endif

#ifdef FS_HAVE_MPI
// The C API only: OpenMPI's deprecated C++ bindings would need libmpi_cxx.
#define OMPI_SKIP_MPICXX 1
#define MPICH_SKIP_MPICXX 1
#include <mpi.h>
#endif

namespace frontier_seg {

namespace {

Comm g_local;

#ifdef FS_HAVE_MPI
void sum_i128(void* in, void* inout, int* len, MPI_Datatype*) {
  auto* a = static_cast<Int128*>(in);
  auto* b = static_cast<Int128*>(inout);
  for (int i = 0; i < *len; ++i) b[i] += a[i];
}

// Large buffers go in pieces: MPI counts are ints.
template <class F> void in_pieces(std::size_t n, std::size_t elem, F f) {
  const std::size_t piece = (std::size_t(1) << 30) / elem;
  for (std::size_t o = 0; o < n; o += piece) f(o, static_cast<int>(std::min(piece, n - o)));
}

class MpiComm : public Comm {
 public:
  MpiComm() {
    MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
    MPI_Comm_size(MPI_COMM_WORLD, &size_);
    MPI_Type_contiguous(16, MPI_BYTE, &i128_);
    MPI_Type_commit(&i128_);
    MPI_Op_create(&sum_i128, 1, &sum_op_);
  }
  int rank() const override { return rank_; }
  int size() const override { return size_; }
  void sum(Int128* v, std::size_t n) override {
    in_pieces(n, 16, [&](std::size_t o, int c) { MPI_Allreduce(MPI_IN_PLACE, v + o, c, i128_, sum_op_, MPI_COMM_WORLD); });
    sent_bytes += n * 16;
  }
  // Only the owner's bytes travel: the sample gather as an allreduce (bitwise OR of rows zeroed
  // elsewhere) moved and reduced all of them, 7.3 MB per restart; with 20 restarts on 6400
  // segments that made 2 ranks slower than one (1.59 vs 1.12 s for the global stage).
  void allgather_in_place(void* buf, const std::vector<std::size_t>& bytes) override {
    sent_bytes += bytes[static_cast<std::size_t>(rank_)];
    std::vector<int> counts, offs;
    if (!int_counts(bytes, counts, offs)) return bcast_parts(buf, bytes);
    MPI_Allgatherv(MPI_IN_PLACE, 0, MPI_BYTE, buf, counts.data(), offs.data(), MPI_BYTE, MPI_COMM_WORLD);
  }
  void gather_in_place(void* buf, const std::vector<std::size_t>& bytes, int root) override {
    if (rank_ != root) sent_bytes += bytes[static_cast<std::size_t>(rank_)];
    std::vector<int> counts, offs;
    if (!int_counts(bytes, counts, offs)) return bcast_parts(buf, bytes);
    const std::size_t me = static_cast<std::size_t>(rank_);
    if (rank_ == root)
      MPI_Gatherv(MPI_IN_PLACE, 0, MPI_BYTE, buf, counts.data(), offs.data(), MPI_BYTE, root, MPI_COMM_WORLD);
    else
      MPI_Gatherv(static_cast<char*>(buf) + offs[me], counts[me], MPI_BYTE, nullptr, nullptr, nullptr, MPI_BYTE, root, MPI_COMM_WORLD);
  }
  void max(double* v, std::size_t n) override {
    MPI_Allreduce(MPI_IN_PLACE, v, static_cast<int>(n), MPI_DOUBLE, MPI_MAX, MPI_COMM_WORLD);
    sent_bytes += n * 8;
  }
  std::vector<std::string> allgather(const std::string& s) override {
    unsigned long long len = s.size();
    std::vector<unsigned long long> lens(static_cast<std::size_t>(size_));
    MPI_Allgather(&len, 1, MPI_UNSIGNED_LONG_LONG, lens.data(), 1, MPI_UNSIGNED_LONG_LONG, MPI_COMM_WORLD);
    const std::vector<std::size_t> bytes(lens.begin(), lens.end());
    std::vector<std::size_t> offs(bytes.size() + 1, 0);
    for (std::size_t r = 0; r < bytes.size(); ++r) offs[r + 1] = offs[r] + bytes[r];
    std::string all(offs.back(), '\0');
    std::copy(s.begin(), s.end(), all.begin() + static_cast<std::ptrdiff_t>(offs[static_cast<std::size_t>(rank_)]));
    allgather_in_place(all.data(), bytes);
    std::vector<std::string> out;
    for (std::size_t r = 0; r < bytes.size(); ++r) out.push_back(all.substr(offs[r], bytes[r]));
    return out;
  }
  void bcast(void* p, std::size_t bytes, int root) override {
    in_pieces(bytes, 1, [&](std::size_t o, int c) { MPI_Bcast(static_cast<char*>(p) + o, c, MPI_BYTE, root, MPI_COMM_WORLD); });
    if (rank_ == root) sent_bytes += bytes;
  }
  void barrier() override { MPI_Barrier(MPI_COMM_WORLD); }
  void alltoallv(const void* send, const std::vector<std::size_t>& send_counts, void* recv, const std::vector<std::size_t>& recv_counts,
                 std::size_t unit) override {
    std::vector<int> sc, sd, rc, rd;
    auto ints = [](const std::vector<std::size_t>& c, std::vector<int>& n, std::vector<int>& o) {
      std::size_t at = 0;
      for (std::size_t v : c) {
        if (v > static_cast<std::size_t>(INT_MAX) || at > static_cast<std::size_t>(INT_MAX))
          throw std::runtime_error("alltoallv: more than INT_MAX units to one rank (internal limit)");
        n.push_back(static_cast<int>(v));
        o.push_back(static_cast<int>(at));
        at += v;
      }
    };
    ints(send_counts, sc, sd);
    ints(recv_counts, rc, rd);
    MPI_Datatype t;
    MPI_Type_contiguous(static_cast<int>(unit), MPI_BYTE, &t);
    MPI_Type_commit(&t);
    MPI_Alltoallv(send, sc.data(), sd.data(), t, recv, rc.data(), rd.data(), t, MPI_COMM_WORLD);
    MPI_Type_free(&t);
    for (std::size_t q = 0; q < send_counts.size(); ++q)
      if (static_cast<int>(q) != rank_) sent_bytes += send_counts[q] * unit;
  }

 private:
  // Each rank's bytes and offset as MPI's int counts; false when the whole does not fit an int.
  static bool int_counts(const std::vector<std::size_t>& bytes, std::vector<int>& counts, std::vector<int>& offs) {
    std::size_t total = 0;
    for (std::size_t b : bytes) total += b;
    if (total > static_cast<std::size_t>(INT_MAX)) return false;
    counts.assign(bytes.size(), 0);
    offs.assign(bytes.size(), 0);
    for (std::size_t r = 0; r < bytes.size(); ++r) {
      counts[r] = static_cast<int>(bytes[r]);
      if (r) offs[r] = offs[r - 1] + counts[r - 1];
    }
    return true;
  }
  // Past MPI's int counts: each rank's part by broadcast, in pieces (every rank receives all).
  static void bcast_parts(void* buf, const std::vector<std::size_t>& bytes) {
    std::size_t off = 0;
    for (std::size_t r = 0; r < bytes.size(); ++r) {
      in_pieces(bytes[r], 1, [&](std::size_t o, int c) {
        MPI_Bcast(static_cast<char*>(buf) + off + o, c, MPI_BYTE, static_cast<int>(r), MPI_COMM_WORLD);
      });
      off += bytes[r];
    }
  }
  int rank_ = 0, size_ = 1;
  MPI_Datatype i128_;
  MPI_Op sum_op_;
};

std::unique_ptr<MpiComm> g_mpi;
bool g_initialized = false;
#endif

// Started by a launcher: OpenMPI's mpirun, or Slurm/PMIx (srun).
bool under_launcher() {
  for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_SIZE", "PMI_RANK"})
    if (std::getenv(v)) return true;
  return false;
}

}  // namespace

void Comm::alltoallv(const void* send, const std::vector<std::size_t>& send_counts, void* recv, const std::vector<std::size_t>& recv_counts,
                     std::size_t unit) {
  (void)recv_counts;
  if (!send_counts.empty() && send_counts[0] > 0) std::memcpy(recv, send, send_counts[0] * unit);
}

bool have_mpi() {
#ifdef FS_HAVE_MPI
  return true;
#else
  return false;
#endif
}

#ifdef __linux__
static bool loopback(const sockaddr_storage& a) {
  if (a.ss_family == AF_INET) return (ntohl(reinterpret_cast<const sockaddr_in&>(a).sin_addr.s_addr) >> 24) == 127;
  if (a.ss_family != AF_INET6) return false;
  const in6_addr& v6 = reinterpret_cast<const sockaddr_in6&>(a).sin6_addr;
  return IN6_IS_ADDR_LOOPBACK(&v6) || (IN6_IS_ADDR_V4MAPPED(&v6) && v6.s6_addr[12] == 127);
}
#endif

// The PMIx client inside MPI talks to its server on this node (mpirun's, orted's, slurmstepd's)
// over loopback TCP with Nagle's algorithm on: MPI_Finalize sends its last small messages behind
// one the server has not acknowledged yet, and the server acknowledges only when its delayed-ACK
// timer fires, 40 ms later. With TCP_NODELAY on that socket MPI_Finalize of 2 ranks here takes
// 5 ms instead of 46-54 ms (`mpirun -np 2 frontier-seg --version`: 0.18 -> 0.14 s).
void no_delay_on_loopback_sockets() {
#ifdef __linux__
  DIR* d = ::opendir("/proc/self/fd");
  if (!d) return;
  const int own = ::dirfd(d);
  while (const dirent* e = ::readdir(d)) {
    char* end = nullptr;
    const long fd = std::strtol(e->d_name, &end, 10);
    if (end == e->d_name || *end || fd == own) continue;
    int type = 0;
    socklen_t len = sizeof type;
    if (::getsockopt(static_cast<int>(fd), SOL_SOCKET, SO_TYPE, &type, &len) != 0 || type != SOCK_STREAM) continue;
    sockaddr_storage peer{};
    socklen_t plen = sizeof peer;
    if (::getpeername(static_cast<int>(fd), reinterpret_cast<sockaddr*>(&peer), &plen) != 0 || !loopback(peer)) continue;
    const int one = 1;
    ::setsockopt(static_cast<int>(fd), IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  }
  ::closedir(d);
#endif
}

void comm_init(int* argc, char*** argv) {
#ifdef FS_HAVE_MPI
  if (!under_launcher()) return;
  // Every rank on this node (mpirun sets both before exec): shared memory is the only transport
  // needed, and OpenMPI's default selection first probes libfabric / PSM2 / UCX for the network:
  // MPI_Init + Finalize of 2 ranks took 0.54 s with the defaults, 0.31 s with these. Only where the
  // user has not chosen; a job spanning nodes keeps OpenMPI's own choice.
  const char* local = std::getenv("OMPI_COMM_WORLD_LOCAL_SIZE");
  const char* world = std::getenv("OMPI_COMM_WORLD_SIZE");
  if (local && world && std::strcmp(local, world) == 0) {
    setenv("OMPI_MCA_pml", "ob1", 0);
    setenv("OMPI_MCA_btl", "self,vader", 0);
  }
  int provided = 0;
  MPI_Init_thread(argc, argv, MPI_THREAD_FUNNELED, &provided);
  g_initialized = true;
  no_delay_on_loopback_sockets();
  int n = 1;
  MPI_Comm_size(MPI_COMM_WORLD, &n);
  if (n > 1) g_mpi = std::make_unique<MpiComm>();
#else
  (void)argc, (void)argv;
  (void)under_launcher;
#endif
}

void comm_finalize() {
#ifdef FS_HAVE_MPI
  g_mpi.reset();
  if (g_initialized) MPI_Finalize();
  g_initialized = false;
#endif
}

void comm_abort(int code) {
#ifdef FS_HAVE_MPI
  if (g_initialized) MPI_Abort(MPI_COMM_WORLD, code);
#endif
  std::_Exit(code);
}

Comm& world() {
#ifdef FS_HAVE_MPI
  if (g_mpi) return *g_mpi;
#endif
  return g_local;
}

}  // namespace frontier_seg

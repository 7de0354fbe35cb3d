#pragma once
// What the distributed segment job needs from MPI, behind an interface so that one process is
// simply the 1-rank case (the same code path, hence the same labels for every rank count).
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace frontier_seg {

// Exact sums of fixed-point values need more than 64 bits (GCC/Clang's 128-bit integer).
__extension__ typedef __int128 Int128;

class Comm {
 public:
  virtual ~Comm() = default;
  virtual int rank() const { return 0; }
  virtual int size() const { return 1; }
  /// Exact element-wise sums over ranks (integers: the order of addition cannot matter).
  virtual void sum(Int128* v, std::size_t n) { (void)v, (void)n; }
  /// In place: rank r's `bytes[r]` bytes, at offset bytes[0] + ... + bytes[r-1] of `buf`, are
  /// filled in by rank r; afterwards every rank holds all of them.
  virtual void allgather_in_place(void* buf, const std::vector<std::size_t>& bytes) { (void)buf, (void)bytes; }
  /// The same onto rank `root` alone: the other ranks' buffers are left as they were.
  virtual void gather_in_place(void* buf, const std::vector<std::size_t>& bytes, int root) { (void)buf, (void)bytes, (void)root; }
  virtual void max(double* v, std::size_t n) { (void)v, (void)n; }
  /// Every rank's string, in rank order.
  virtual std::vector<std::string> allgather(const std::string& s) { return {s}; }
  virtual void bcast(void* p, std::size_t bytes, int root) { (void)p, (void)bytes, (void)root; }
  virtual void barrier() {}
  /// Rank r sends send_counts[q] units of `unit` bytes to each rank q (from `send`, in rank order)
  /// and receives recv_counts[q] units from each rank q (into `recv`, in rank order). One rank:
  /// a copy.
  virtual void alltoallv(const void* send, const std::vector<std::size_t>& send_counts, void* recv,
                         const std::vector<std::size_t>& recv_counts, std::size_t unit);
  /// Bytes this rank has sent in collectives so far (bench).
  std::uint64_t sent_bytes = 0;
};

/// MPI when the process was started by an MPI launcher (mpirun, srun) and the build has MPI,
/// else a 1-rank Comm. comm_init() must run first (in main), comm_finalize() last.
void comm_init(int* argc, char*** argv);
void comm_finalize();
/// Ends every rank at once (a rank that cannot report through the collectives).
[[noreturn]] void comm_abort(int code);
Comm& world();
/// True when built with MPI support.
bool have_mpi();
/// Sets TCP_NODELAY on this process's TCP sockets connected to a loopback address (comm_init
/// does, after MPI_Init: the PMIx client's link to its server). A no-op off Linux.
void no_delay_on_loopback_sockets();

}  // namespace frontier_seg

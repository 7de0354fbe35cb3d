#pragma once
// One thread setting for BLAS, OpenMP and OpenCV so the three never oversubscribe the cores.
#include <string>

namespace frontier_seg {
/// Sets BLAS, OpenMP and OpenCV to `threads` (0 = all cores this process may run on). Returns the
/// count in force.
int set_threads(int threads);
/// The cores this process may run on: its CPU affinity (taskset, a container's cpuset, a launcher's
/// binding), and no more than its cgroup's CPU quota (docker --cpus, a Kubernetes CPU limit)
/// allows — not the machine's count.
int available_cores();
/// --threads 0 for one of `ranks_on_node` ranks sharing a node: its share of the node's CPUs (at
/// most the cgroup quota), or fewer where its affinity says so.
int rank_share(int ranks_on_node);
/// CPUs the cgroup quota of this process allows, rounded up (0: no quota): cgroup v2's cpu.max, or
/// v1's cpu.cfs_quota_us / cpu.cfs_period_us, of the process's own cgroup and each one above it,
/// the smallest. `root` prefixes /proc and /sys (tests).
int cgroup_cpu_quota(const std::string& root = "");
/// The count last set (before any call: OpenMP's, i.e. OMP_NUM_THREADS or all cores).
int current_threads();
/// Turns OpenMP's dynamic team sizes off for the calling thread's regions (set_threads() and the
/// Segmenter call it): oneDNN and our parallel loops need the teams they planned for.
void no_dynamic_teams();

/// While alive: BLAS and the calling thread's OpenMP regions use `n` threads; the destructor
/// puts back the counts it found. For a stage that shares the cores with a StageWorker job.
class ThreadShare {
 public:
  explicit ThreadShare(int n);
  ~ThreadShare();
  ThreadShare(const ThreadShare&) = delete;
  ThreadShare& operator=(const ThreadShare&) = delete;

 private:
  int omp_before_, blas_before_;
};
}  // namespace frontier_seg

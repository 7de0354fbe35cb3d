#include "common/threads.hpp"

#include <omp.h>
#include <sched.h>

#include <algorithm>

#include <opencv2/core.hpp>
#include <thread>

extern "C" void openblas_set_num_threads(int);
extern "C" int openblas_get_num_threads(void);

namespace frontier_seg {

static int g_threads = 0;

int available_cores() {
  // A robot's perception process is often pinned (taskset, a cpuset, a container's --cpuset-cpus):
  // hardware_concurrency() counts the machine's CPUs, so --threads 0 ran 2 threads on 1 allowed CPU.
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof(set), &set) == 0) {
    const int n = CPU_COUNT(&set);
    if (n > 0) return n;
  }
  return std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
}

int set_threads(int threads) {
  const int cores = available_cores();
  const int n = threads > 0 ? threads : cores;
  openblas_set_num_threads(n);
  omp_set_num_threads(n);
  no_dynamic_teams();
  // OpenCV runs its parallel_for on top of our OpenMP/BLAS work only in stages that use neither.
  // Capped at the cores: Debian's OpenCV runs on TBB, which prints a warning to stderr for more
  // workers than the CPUs it may use (the library never prints) — and on one allowed CPU for any
  // worker at all, so one thread is OpenCV's sequential mode (0).
  const int cv_threads = std::min(n, cores);
  cv::setNumThreads(cv_threads > 1 ? cv_threads : 0);
  g_threads = n;
  return n;
}

ThreadShare::ThreadShare(int n) : omp_before_(omp_get_max_threads()), blas_before_(openblas_get_num_threads()) {
  // OpenBLAS's OpenMP build takes the caller's OpenMP thread count but keeps a global copy, so set
  // both, and put both back as they were.
  omp_set_num_threads(n);
  openblas_set_num_threads(n);
  no_dynamic_teams();  // a helper thread starts with the environment's OpenMP settings
}

ThreadShare::~ThreadShare() {
  omp_set_num_threads(omp_before_);
  openblas_set_num_threads(blas_before_);
}

void no_dynamic_teams() {
  // oneDNN plans a primitive's work for omp_get_max_threads() threads; a dynamic team
  // (OMP_DYNAMIC=true) smaller than that leaves part of the work undone.
  omp_set_dynamic(0);
}

int current_threads() {
  // Before any set_threads() (a library user who manages threads): what OpenMP will use, which
  // honours OMP_NUM_THREADS.
  if (g_threads == 0) return std::max(1, omp_get_max_threads());
  return g_threads;
}

}  // namespace frontier_seg

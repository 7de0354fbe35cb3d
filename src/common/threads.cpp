#include "common/threads.hpp"

#include <omp.h>

#include <algorithm>

#include <opencv2/core.hpp>
#include <thread>

extern "C" void openblas_set_num_threads(int);
extern "C" int openblas_get_num_threads(void);

namespace frontier_seg {

static int g_threads = 0;

int set_threads(int threads) {
  int n = threads > 0 ? threads : static_cast<int>(std::thread::hardware_concurrency());
  if (n <= 0) n = 1;
  openblas_set_num_threads(n);
  omp_set_num_threads(n);
  no_dynamic_teams();
  // OpenCV runs its parallel_for on top of our OpenMP/BLAS work only in stages that use neither.
  // Capped at the cores: Debian's OpenCV runs on TBB, which prints a warning to stderr for more
  // workers than cores (the library never prints).
  const int cores = static_cast<int>(std::thread::hardware_concurrency());
  cv::setNumThreads(cores > 0 ? std::min(n, cores) : n);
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

#include "common/threads.hpp"

#include <omp.h>

#include <opencv2/core.hpp>
#include <thread>

extern "C" void openblas_set_num_threads(int);

namespace frontier_seg {

static int g_threads = 0;

int set_threads(int threads) {
  int n = threads > 0 ? threads : static_cast<int>(std::thread::hardware_concurrency());
  if (n <= 0) n = 1;
  openblas_set_num_threads(n);
  omp_set_num_threads(n);
  // OpenCV runs its parallel_for on top of our OpenMP/BLAS work only in stages that use neither.
  cv::setNumThreads(n);
  g_threads = n;
  return n;
}

ThreadShare::ThreadShare(int n) {
  // OpenBLAS's OpenMP build takes the caller's OpenMP thread count but keeps a global copy, so set
  // both, and set both back.
  omp_set_num_threads(n);
  openblas_set_num_threads(n);
}

ThreadShare::~ThreadShare() {
  const int n = current_threads();
  omp_set_num_threads(n);
  openblas_set_num_threads(n);
}

int current_threads() {
  if (g_threads == 0) {
    int n = static_cast<int>(std::thread::hardware_concurrency());
    return n > 0 ? n : 1;
  }
  return g_threads;
}

}  // namespace frontier_seg

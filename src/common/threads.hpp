#pragma once
// One thread setting for BLAS, OpenMP and OpenCV so the three never oversubscribe the cores.
namespace frontier_seg {
/// Sets BLAS, OpenMP and OpenCV to `threads` (0 = all cores). Returns the count in force.
int set_threads(int threads);
/// The count last set (all cores before any call).
int current_threads();
}  // namespace frontier_seg

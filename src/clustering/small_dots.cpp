#include "clustering/kmeans_parts.hpp"

#if defined(__x86_64__)
#include <immintrin.h>
#endif

#include "common/simd_clones.hpp"

namespace frontier_seg::km {

// Plain dot products with 16 lane accumulators, four centres per pass over a point so each load of
// x_i feeds four products; cloned for AVX2 / AVX-512. Its arithmetic defines the result: per
// (point, centre) lane-wise multiply-adds over d in steps of 16 (fused in the AVX-512 clone),
// then the tail's products and the 16 lanes added in order.
FS_CLONES_AVX512_AVX2 void small_dots_reference(std::size_t rows, std::size_t d,
                                                                                       const float* x, std::size_t m,
                                                                                       const float* c, float* dist) {
  constexpr std::size_t L = 16;
  const std::size_t dv = d / L * L;
  for (std::size_t i = 0; i < rows; ++i) {
    const float* r = x + i * d;
    std::size_t j = 0;
    for (; j + 4 <= m; j += 4) {
      const float *q0 = c + j * d, *q1 = q0 + d, *q2 = q1 + d, *q3 = q2 + d;
      float a0[L] = {}, a1[L] = {}, a2[L] = {}, a3[L] = {};
      for (std::size_t e = 0; e < dv; e += L)
        for (std::size_t l = 0; l < L; ++l) {
          const float v = r[e + l];
          a0[l] += v * q0[e + l];
          a1[l] += v * q1[e + l];
          a2[l] += v * q2[e + l];
          a3[l] += v * q3[e + l];
        }
      float t0 = 0, t1 = 0, t2 = 0, t3 = 0;
      for (std::size_t e = dv; e < d; ++e) {
        t0 += r[e] * q0[e];
        t1 += r[e] * q1[e];
        t2 += r[e] * q2[e];
        t3 += r[e] * q3[e];
      }
      for (std::size_t l = 0; l < L; ++l) {
        t0 += a0[l];
        t1 += a1[l];
        t2 += a2[l];
        t3 += a3[l];
      }
      dist[i * m + j] = t0;
      dist[i * m + j + 1] = t1;
      dist[i * m + j + 2] = t2;
      dist[i * m + j + 3] = t3;
    }
    for (; j < m; ++j) {
      const float* q = c + j * d;
      float acc[L] = {};
      for (std::size_t e = 0; e < dv; e += L)
        for (std::size_t l = 0; l < L; ++l) acc[l] += r[e + l] * q[e + l];
      float t = 0;
      for (std::size_t e = dv; e < d; ++e) t += r[e] * q[e];
      for (std::size_t l = 0; l < L; ++l) t += acc[l];
      dist[i * m + j] = t;
    }
  }
}

#if defined(__x86_64__)
namespace {

// The AVX-512 kernel: R points x M centres per pass (R*M zmm accumulators), so each load feeds
// R or M products instead of one point's four; every (point, centre) result is formed exactly as
// in small_dots_reference's avx512f clone (tests: bitwise equal), so the seeding, and the labels,
// do not change. k-means++ at the pipeline's shapes (n 2000-4096, d 448, m 5-6):
// 3-4x faster per distance pass (bench: few_distances row).
// d % 16 == 0 (small_dots() sends other dimensions to the reference), so there is no tail.
template <int R, int M>
__attribute__((target("avx512f"))) void dots_block(std::size_t d, const float* x, const float* c, std::size_t ldd, float* dist) {
  __m512 acc[R][M];
  for (int r = 0; r < R; ++r)
    for (int j = 0; j < M; ++j) acc[r][j] = _mm512_setzero_ps();
  for (std::size_t e = 0; e < d; e += 16) {
    __m512 xr[R];
    for (int r = 0; r < R; ++r) xr[r] = _mm512_loadu_ps(x + static_cast<std::size_t>(r) * d + e);
    for (int j = 0; j < M; ++j) {
      const __m512 q = _mm512_loadu_ps(c + static_cast<std::size_t>(j) * d + e);
      for (int r = 0; r < R; ++r) acc[r][j] = _mm512_fmadd_ps(xr[r], q, acc[r][j]);
    }
  }
  for (int r = 0; r < R; ++r)
    for (int j = 0; j < M; ++j) {
      float t = 0;
      alignas(64) float lanes[16];
      _mm512_store_ps(lanes, acc[r][j]);
      for (int l = 0; l < 16; ++l) t += lanes[l];
      dist[static_cast<std::size_t>(r) * ldd + static_cast<std::size_t>(j)] = t;
    }
}

template <int R>
__attribute__((target("avx512f"))) void dots_rows(std::size_t d, const float* x, std::size_t m, const float* c, float* dist) {
  std::size_t j = 0;
  for (; j + 6 <= m; j += 6) dots_block<R, 6>(d, x, c + j * d, m, dist + j);
  switch (m - j) {
    case 5: dots_block<R, 5>(d, x, c + j * d, m, dist + j); break;
    case 4: dots_block<R, 4>(d, x, c + j * d, m, dist + j); break;
    case 3: dots_block<R, 3>(d, x, c + j * d, m, dist + j); break;
    case 2: dots_block<R, 2>(d, x, c + j * d, m, dist + j); break;
    case 1: dots_block<R, 1>(d, x, c + j * d, m, dist + j); break;
    default: break;
  }
}

}  // namespace

bool small_dots_blocked() {
  static const bool on = __builtin_cpu_supports("avx512f");
  return on;
}

__attribute__((target("avx512f"))) void small_dots_avx512(std::size_t rows, std::size_t d, const float* x, std::size_t m,
                                                           const float* c, float* dist) {
  std::size_t i = 0;
  for (; i + 4 <= rows; i += 4) dots_rows<4>(d, x + i * d, m, c, dist + i * m);
  switch (rows - i) {
    case 3: dots_rows<3>(d, x + i * d, m, c, dist + i * m); break;
    case 2: dots_rows<2>(d, x + i * d, m, c, dist + i * m); break;
    case 1: dots_rows<1>(d, x + i * d, m, c, dist + i * m); break;
    default: break;
  }
}

#else
// No AVX-512 outside x86-64: small_dots() runs the reference, vectorised for the baseline ISA.
bool small_dots_blocked() { return false; }

void small_dots_avx512(std::size_t rows, std::size_t d, const float* x, std::size_t m, const float* c, float* dist) {
  small_dots_reference(rows, d, x, m, c, dist);
}
#endif

void small_dots(std::size_t rows, std::size_t d, const float* x, std::size_t m, const float* c, float* dist) {
  // Where d is not a multiple of 16 the reference's tail of products is what GCC made of a
  // scalar loop (fused in part: neither all-fused nor all-rounded reproduces it; e.g. d 14, the
  // color backbone's), so those dimensions keep the reference.
  if (small_dots_blocked() && d % 16 == 0) small_dots_avx512(rows, d, x, m, c, dist);
  else small_dots_reference(rows, d, x, m, c, dist);
}

}  // namespace frontier_seg::km

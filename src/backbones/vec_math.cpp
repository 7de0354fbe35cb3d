#include "backbones/vec_math.hpp"
#include "common/simd_clones.hpp"
#include "common/simd_warnings.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>

#if defined(__x86_64__)
#include <immintrin.h>
#endif

namespace frontier_seg {

namespace {

// Cephes expf (constants in vec_math.hpp), the 2^n scaling built from the exponent bits.
inline __attribute__((always_inline)) float exp_poly(float x) {
  using namespace cephes_exp;
  x = std::min(88.0f, std::max(-87.0f, x));
  const float n = std::floor(x * kLog2e + 0.5f);
  float r = x - n * kLn2Hi;
  r = r - n * kLn2Lo;
  float p = kP[0];
  for (int i = 1; i < 6; ++i) p = p * r + kP[i];
  p = p * r * r + r + 1.0f;
  const std::int32_t bits = (static_cast<std::int32_t>(n) + 127) << 23;
  float scale;
  std::memcpy(&scale, &bits, sizeof scale);
  return p * scale;
}

constexpr int kLanes = 16;

}  // namespace

FS_CLONES_AVX512_AVX2 void exp_array(const float* x, float* y, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i) y[i] = exp_poly(x[i]);
}

#if defined(__x86_64__)
FS_SIMD_WARNINGS_OFF
// x[j] <- exp(x[j] - m) over n values; returns 1 / sum. exp as Cephes expf (Cody-Waite
// reduction, degree-6 polynomial) with the 2^n scaling by vscalefps, which also flushes
// arguments far below the maximum to 0 without a clamp.
__attribute__((target("avx512f"))) float exp_shifted_row_avx512(float* x, int n, float m) {
  using namespace cephes_exp;
  const __m512 vm = _mm512_set1_ps(m), one = _mm512_set1_ps(1.0f);
  __m512 sum = _mm512_setzero_ps();
  for (int j = 0; j < n; j += 16) {
    const __mmask16 k = n - j >= 16 ? static_cast<__mmask16>(0xFFFF) : static_cast<__mmask16>((1u << (n - j)) - 1);
    const __m512 d = _mm512_sub_ps(_mm512_maskz_loadu_ps(k, x + j), vm);
    const __m512 t = _mm512_roundscale_ps(_mm512_mul_ps(d, _mm512_set1_ps(kLog2e)), _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
    const __m512 r = _mm512_fnmadd_ps(t, _mm512_set1_ps(kLn2Lo), _mm512_fnmadd_ps(t, _mm512_set1_ps(kLn2Hi), d));
    __m512 p = _mm512_set1_ps(kP[0]);
    for (int i = 1; i < 6; ++i) p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(kP[i]));
    p = _mm512_fmadd_ps(_mm512_mul_ps(p, r), r, _mm512_add_ps(r, one));
    const __m512 e = _mm512_scalef_ps(p, t);
    _mm512_mask_storeu_ps(x + j, k, e);
    sum = _mm512_mask_add_ps(sum, k, sum, e);  // lanes past n hold exp(-m), not 0
  }
  return 1.0f / _mm512_reduce_add_ps(sum);
}

__attribute__((target("avx512f"))) float row_max_avx512(const float* x, int n) {
  __m512 m = _mm512_set1_ps(-INFINITY);
  int j = 0;
  for (; j + 16 <= n; j += 16) m = _mm512_max_ps(m, _mm512_loadu_ps(x + j));
  if (j < n) {
    const __mmask16 k = static_cast<__mmask16>((1u << (n - j)) - 1);
    m = _mm512_mask_max_ps(m, k, m, _mm512_maskz_loadu_ps(k, x + j));
  }
  return _mm512_reduce_max_ps(m);
}

__attribute__((target("avx2,fma"))) float exp_shifted_row_avx2(float* x, int n, float m) {
  using namespace cephes_exp;
  const __m256 vm = _mm256_set1_ps(m), lo = _mm256_set1_ps(-87.0f), one = _mm256_set1_ps(1.0f);
  __m256 sum = _mm256_setzero_ps();
  int j = 0;
  for (; j + 8 <= n; j += 8) {
    const __m256 d = _mm256_max_ps(_mm256_sub_ps(_mm256_loadu_ps(x + j), vm), lo);
    const __m256 t = _mm256_round_ps(_mm256_mul_ps(d, _mm256_set1_ps(kLog2e)), _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
    const __m256 r = _mm256_fnmadd_ps(t, _mm256_set1_ps(kLn2Lo), _mm256_fnmadd_ps(t, _mm256_set1_ps(kLn2Hi), d));
    __m256 p = _mm256_set1_ps(kP[0]);
    for (int i = 1; i < 6; ++i) p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(kP[i]));
    p = _mm256_fmadd_ps(_mm256_mul_ps(p, r), r, _mm256_add_ps(r, one));
    const __m256i bits = _mm256_slli_epi32(_mm256_add_epi32(_mm256_cvtps_epi32(t), _mm256_set1_epi32(127)), 23);
    const __m256 e = _mm256_mul_ps(p, _mm256_castsi256_ps(bits));
    _mm256_storeu_ps(x + j, e);
    sum = _mm256_add_ps(sum, e);
  }
  float lanes[8];
  _mm256_storeu_ps(lanes, sum);
  double z = 0;
  for (float l : lanes) z += l;
  for (; j < n; ++j) z += (x[j] = std::exp(std::max(x[j] - m, -87.0f)));
  return static_cast<float>(1.0 / z);
}

__attribute__((target("avx2"))) float row_max_avx2(const float* x, int n) {
  __m256 m = _mm256_set1_ps(-INFINITY);
  int j = 0;
  for (; j + 8 <= n; j += 8) m = _mm256_max_ps(m, _mm256_loadu_ps(x + j));
  float l[8];
  _mm256_storeu_ps(l, m);
  float mx = *std::max_element(l, l + 8);
  for (; j < n; ++j) mx = std::max(mx, x[j]);
  return mx;
}
FS_SIMD_WARNINGS_ON
#endif

namespace {
// The portable rows. GCC 12 vectorises their exp pass but leaves the max pass scalar, hence the
// intrinsic rows above where the CPU has them.
FS_CLONES_AVX512_AVX2 void softmax_numerators_loops(int rows, int n, std::size_t ld, float* x,
                                                                                           float* inv_sum) {
  for (int r = 0; r < rows; ++r) {
    float* v = x + static_cast<std::size_t>(r) * ld;
    // Lane-wise max and sum in fixed-width chunks so the reductions vectorise without -ffast-math.
    float m[kLanes];
    for (int l = 0; l < kLanes; ++l) m[l] = -INFINITY;
    int j = 0;
    for (; j + kLanes <= n; j += kLanes)
      for (int l = 0; l < kLanes; ++l) m[l] = std::max(m[l], v[j + l]);
    float mx = -INFINITY;
    for (int l = 0; l < kLanes; ++l) mx = std::max(mx, m[l]);
    for (; j < n; ++j) mx = std::max(mx, v[j]);
    float s[kLanes] = {};
    j = 0;
    for (; j + kLanes <= n; j += kLanes)
      for (int l = 0; l < kLanes; ++l) {
        const float e = exp_poly(v[j + l] - mx);
        v[j + l] = e;
        s[l] += e;
      }
    double z = 0;
    for (int l = 0; l < kLanes; ++l) z += s[l];
    for (; j < n; ++j) z += (v[j] = exp_poly(v[j] - mx));
    inv_sum[r] = static_cast<float>(1.0 / z);
  }
}

}  // namespace

bool simd_avx512_available() {
#if defined(__x86_64__)
  return __builtin_cpu_supports("avx512f");
#else
  return false;
#endif
}

bool simd_avx2_available() {
#if defined(__x86_64__)
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#else
  return false;
#endif
}

// Per row with the intrinsic kernels: the loop version's scalar max pass was 2/3 of the bf16
// attention's softmax time (ViT-B 518^2, one thread: 13.7 ms of a 40 ms layer).
void softmax_numerators(int rows, int n, std::size_t ld, float* x, float* inv_sum) {
#if defined(__x86_64__)
  static const int level = simd_avx512_available() ? 2 : simd_avx2_available() ? 1 : 0;
  if (level > 0) {
    for (int r = 0; r < rows; ++r) {
      float* v = x + static_cast<std::size_t>(r) * ld;
      inv_sum[r] = level == 2 ? exp_shifted_row_avx512(v, n, row_max_avx512(v, n)) : exp_shifted_row_avx2(v, n, row_max_avx2(v, n));
    }
    return;
  }
#endif
  softmax_numerators_loops(rows, n, ld, x, inv_sum);
}

FS_CLONES_AVX512_AVX2 void layer_norm_row(const float* x, int n, const float* g, const float* b,
                                                                                 float eps, float* y) {
  float s[kLanes] = {};
  int j = 0;
  for (; j + kLanes <= n; j += kLanes)
    for (int l = 0; l < kLanes; ++l) s[l] += x[j + l];
  double total = 0;
  for (int l = 0; l < kLanes; ++l) total += s[l];
  for (; j < n; ++j) total += x[j];
  const float mean = static_cast<float>(total / n);
  float q[kLanes] = {};
  j = 0;
  for (; j + kLanes <= n; j += kLanes)
    for (int l = 0; l < kLanes; ++l) {
      const float d = x[j + l] - mean;
      q[l] += d * d;
    }
  double var = 0;
  for (int l = 0; l < kLanes; ++l) var += q[l];
  for (; j < n; ++j) var += static_cast<double>(x[j] - mean) * (x[j] - mean);
  const float inv = static_cast<float>(1.0 / std::sqrt(var / n + eps));
  for (int c = 0; c < n; ++c) y[c] = (x[c] - mean) * inv * g[c] + b[c];
}

}  // namespace frontier_seg

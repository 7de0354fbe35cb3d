#include "backbones/vec_math.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>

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

__attribute__((target_clones("avx512f", "avx2", "default"))) void exp_array(const float* x, float* y, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i) y[i] = exp_poly(x[i]);
}

__attribute__((target_clones("avx512f", "avx2", "default"))) void softmax_numerators(int rows, int n, std::size_t ld, float* x,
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

__attribute__((target_clones("avx512f", "avx2", "default"))) void layer_norm_row(const float* x, int n, const float* g, const float* b,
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

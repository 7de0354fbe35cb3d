#pragma once
// Vectorised elementwise kernels of the transformer forward (GELU runs fused in oneDNN's matmul).
// libm's expf is a scalar call and was ~12 % of a ViT forward; these are plain loops the compiler vectorises, cloned for AVX2 and
// AVX-512 at load time (the library itself is built for baseline x86-64).
#include <cstddef>

namespace frontier_seg {

/// Cephes expf, shared by the loops here and the SIMD exps of attention.cpp:
/// exp(x) = 2^n exp(r), n = round(x log2 e), r = x - n ln 2 (ln 2 split into hi + lo, Cody-Waite),
/// exp(r) = 1 + r + r^2 P(r) with P of degree 5 (coefficients from the highest power down).
namespace cephes_exp {
constexpr float kLog2e = 1.44269504088896341f, kLn2Hi = 0.693359375f, kLn2Lo = -2.12194440e-4f;
constexpr float kP[6] = {1.9875691500e-4f, 1.3981999507e-3f, 8.3334519073e-3f, 4.1665795894e-2f, 1.6666665459e-1f, 5.0000001201e-1f};
}  // namespace cephes_exp

/// Row-wise softmax numerators, in place: for each of `rows` rows of `n` floats (row stride ld),
/// x[j] <- exp(x[j] - max_j x) and inv_sum[r] = 1 / sum_j of the new values. The caller applies
/// inv_sum to the (narrower) product with V instead of to the score row. AVX-512 / AVX2 rows at
/// run time where the CPU has them; far below the maximum the AVX-512 row gives 0, the others
/// exp(-87).
void softmax_numerators(int rows, int n, std::size_t ld, float* x, float* inv_sum);

#if defined(__x86_64__)
/// One softmax row's numerators x[j] <- exp(x[j] - m) over n values; returns 1 / their sum. Only
/// where the CPU has the instruction set (AVX-512F; AVX2 + FMA).
float exp_shifted_row_avx512(float* x, int n, float m);
float exp_shifted_row_avx2(float* x, int n, float m);
/// max_j x[j] over n >= 1 values; same requirement.
float row_max_avx512(const float* x, int n);
float row_max_avx2(const float* x, int n);
#endif

/// LayerNorm of one row of n floats: y = (x - mean) / sqrt(var + eps) * g + b (y may alias x),
/// mean and biased variance as two passes of lane-wise float sums combined in double: a single
/// double accumulator is a serial dependency chain, 10x slower than the rest of the row.
void layer_norm_row(const float* x, int n, const float* g, const float* b, float eps, float* y);

/// Whether this CPU runs the AVX-512 (AVX-512F) / AVX2 (AVX2 + FMA) kernels here and in
/// attention.cpp (false off x86-64).
bool simd_avx512_available();
bool simd_avx2_available();

/// exp(x) elementwise (y may alias x), ~1 ulp for x in [-87, 88]; below -87 the result is exp(-87).
void exp_array(const float* x, float* y, std::size_t n);

}  // namespace frontier_seg

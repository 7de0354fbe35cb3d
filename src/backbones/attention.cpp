#include "backbones/attention.hpp"

#include <cblas.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstring>

#include "backbones/vec_math.hpp"
#include "common/simd_warnings.hpp"

#if defined(__x86_64__)
#include <immintrin.h>
#endif

namespace frontier_seg {

namespace {

constexpr int kHead = 64;         // head width of every DINOv2 size
constexpr float kScale = 0.125f;  // 1 / sqrt(64): a power of two, so scaling q first is exact
constexpr int kQueryBlock = 48;   // query rows per task (4 score tiles): the score block stays in L2
constexpr int kKeyTile = 32;      // keys per packed K tile: one AVX-512 score tile, two AVX2 ones
constexpr int kKeyChunk = 128;    // keys per P.V pass: that chunk of V (32 KB) stays in L1

// Copies head h's keys and values out of qkv. Values go to [T][64]; keys to [T][64] as well
// (BLAS path) or, blocked for the SIMD score tiles, to [T/32][64][32] with the keys past T zero.
void pack_head(int T, int D, const float* qkv, int h, bool blocked_keys, float* k, float* v) {
  const std::size_t ld = 3 * static_cast<std::size_t>(D);
  for (int j = 0; j < T; ++j)
    std::memcpy(v + static_cast<std::size_t>(j) * kHead, qkv + static_cast<std::size_t>(j) * ld + 2 * D + h * kHead, kHead * sizeof(float));
  if (!blocked_keys) {
    for (int j = 0; j < T; ++j)
      std::memcpy(k + static_cast<std::size_t>(j) * kHead, qkv + static_cast<std::size_t>(j) * ld + D + h * kHead, kHead * sizeof(float));
    return;
  }
  const int tiles = (T + kKeyTile - 1) / kKeyTile;
  for (int b = 0; b < tiles; ++b) {
    float* dst = k + static_cast<std::size_t>(b) * kKeyTile * kHead;
    const int n = std::min(kKeyTile, T - b * kKeyTile);
    for (int c = 0; c < kHead; ++c) {
      float* row = dst + c * kKeyTile;
      for (int j = 0; j < n; ++j) row[j] = qkv[static_cast<std::size_t>(b * kKeyTile + j) * ld + D + h * kHead + c];
      for (int j = n; j < kKeyTile; ++j) row[j] = 0.0f;
    }
  }
}

// The task's queries times the scale, [rows][64].
void pack_queries(int r0, int rows, int D, const float* qkv, int h, float* q) {
  const std::size_t ld = 3 * static_cast<std::size_t>(D);
  for (int r = 0; r < rows; ++r) {
    const float* src = qkv + static_cast<std::size_t>(r0 + r) * ld + h * kHead;
    for (int c = 0; c < kHead; ++c) q[r * kHead + c] = src[c] * kScale;
  }
}

// One (head, query block) task through OpenBLAS: single-threaded sgemm inside the caller's
// parallel loop (OpenBLAS does not fork inside a parallel region).
void task_blas(int T, int rows, const float* q, const float* k, const float* v, float* s, float* inv, float* o) {
  cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, rows, T, kHead, 1.0f, q, kHead, k, kHead, 0.0f, s, T);
  softmax_numerators(rows, T, static_cast<std::size_t>(T), s, inv);
  cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, rows, kHead, T, 1.0f, s, T, v, kHead, 0.0f, o, kHead);
}

#if defined(__x86_64__)
FS_SIMD_WARNINGS_OFF

// S[r][0..31] = q_r . k_j for MR query rows and one 32-key tile; vmax[r] (16 lanes) tracks
// each row's running maximum over the valid keys (masks m0/m1 drop the zero padding keys).
template <int MR>
__attribute__((target("avx512f"), always_inline)) inline void score_tile(const float* q, const float* kt, float* s, std::size_t lds,
                                                                       float* vmax, __mmask16 m0, __mmask16 m1) {
  __m512 a0[MR], a1[MR];
  for (int r = 0; r < MR; ++r) a0[r] = a1[r] = _mm512_setzero_ps();
  for (int c = 0; c < kHead; ++c) {
    const __m512 b0 = _mm512_loadu_ps(kt + c * kKeyTile), b1 = _mm512_loadu_ps(kt + c * kKeyTile + 16);
    for (int r = 0; r < MR; ++r) {
      const __m512 x = _mm512_set1_ps(q[r * kHead + c]);
      a0[r] = _mm512_fmadd_ps(x, b0, a0[r]);
      a1[r] = _mm512_fmadd_ps(x, b1, a1[r]);
    }
  }
  for (int r = 0; r < MR; ++r) {
    _mm512_storeu_ps(s + r * lds, a0[r]);
    _mm512_storeu_ps(s + r * lds + 16, a1[r]);
    __m512 m = _mm512_loadu_ps(vmax + 16 * r);
    m = _mm512_mask_max_ps(m, m0, m, a0[r]);
    m = _mm512_mask_max_ps(m, m1, m, a1[r]);
    _mm512_storeu_ps(vmax + 16 * r, m);
  }
}

// o[r][0..63] (+)= sum_j p[r][j] v[j][0..63] over nj keys for MR rows.
template <int MR>
__attribute__((target("avx512f"), always_inline)) inline void pv_tile(const float* p, std::size_t ldp, const float* v, int nj, float* o,
                                                                    bool first) {
  __m512 acc[MR][4];
  for (int r = 0; r < MR; ++r)
    for (int x = 0; x < 4; ++x) acc[r][x] = first ? _mm512_setzero_ps() : _mm512_loadu_ps(o + r * kHead + 16 * x);
  for (int j = 0; j < nj; ++j) {
    const float* vr = v + j * kHead;
    const __m512 b0 = _mm512_loadu_ps(vr), b1 = _mm512_loadu_ps(vr + 16), b2 = _mm512_loadu_ps(vr + 32), b3 = _mm512_loadu_ps(vr + 48);
    for (int r = 0; r < MR; ++r) {
      const __m512 x = _mm512_set1_ps(p[r * ldp + j]);
      acc[r][0] = _mm512_fmadd_ps(x, b0, acc[r][0]);
      acc[r][1] = _mm512_fmadd_ps(x, b1, acc[r][1]);
      acc[r][2] = _mm512_fmadd_ps(x, b2, acc[r][2]);
      acc[r][3] = _mm512_fmadd_ps(x, b3, acc[r][3]);
    }
  }
  for (int r = 0; r < MR; ++r)
    for (int x = 0; x < 4; ++x) _mm512_storeu_ps(o + r * kHead + 16 * x, acc[r][x]);
}

// Row counts are compile-time in the tiles (accumulators stay in registers): full tiles of 12 or 6
// rows, then one tile of the remaining rows, sized by this switch (AVX-512 and AVX2 alike).
#define FS_ROW_TAIL(n, TILE)                                                                                 \
  switch (n) {                                                                                             \
    case 11: TILE(11); break;                                                                              \
    case 10: TILE(10); break;                                                                              \
    case 9: TILE(9); break;                                                                                \
    case 8: TILE(8); break;                                                                                \
    case 7: TILE(7); break;                                                                                \
    case 6: TILE(6); break;                                                                                \
    case 5: TILE(5); break;                                                                                \
    case 4: TILE(4); break;                                                                                \
    case 3: TILE(3); break;                                                                                \
    case 2: TILE(2); break;                                                                                \
    case 1: TILE(1); break;                                                                                \
    default: break;                                                                                        \
  }

__attribute__((target("avx512f"))) void score_rows(int rows, const float* q, const float* kt, float* s, std::size_t lds, float* vmax,
                                                   __mmask16 m0, __mmask16 m1) {
  int r = 0;
  for (; r + 12 <= rows; r += 12) score_tile<12>(q + r * kHead, kt, s + r * lds, lds, vmax + 16 * r, m0, m1);
#define FS_SCORE(K) score_tile<K>(q + r * kHead, kt, s + r * lds, lds, vmax + 16 * r, m0, m1)
  FS_ROW_TAIL(rows - r, FS_SCORE)
#undef FS_SCORE
}

__attribute__((target("avx512f"))) void pv_rows(int rows, const float* p, std::size_t ldp, const float* v, int nj, float* o, bool first) {
  int r = 0;
  for (; r + 6 <= rows; r += 6) pv_tile<6>(p + r * ldp, ldp, v, nj, o + r * kHead, first);
#define FS_PV(K) pv_tile<K>(p + r * ldp, ldp, v, nj, o + r * kHead, first)
  FS_ROW_TAIL(rows - r, FS_PV)
#undef FS_PV
}

__attribute__((target("avx512f"))) float max16(const float* v) { return _mm512_reduce_max_ps(_mm512_loadu_ps(v)); }

// One (head, query block) task with the AVX-512 tiles. s: rows x ldp scores (ldp = keys rounded
// up to the tile), vmax: rows x 16 running maxima, o: rows x 64.
void task_avx512(int T, int rows, const float* q, const float* kt, const float* v, float* s, std::size_t ldp, float* vmax, float* inv,
                 float* o) {
  const int tiles = (T + kKeyTile - 1) / kKeyTile, tail = T - (tiles - 1) * kKeyTile;
  const __mmask16 t0 = tail >= 16 ? static_cast<__mmask16>(0xFFFF) : static_cast<__mmask16>((1u << tail) - 1);
  const __mmask16 t1 = tail >= 32 ? static_cast<__mmask16>(0xFFFF) : tail <= 16 ? static_cast<__mmask16>(0) : static_cast<__mmask16>((1u << (tail - 16)) - 1);
  std::fill(vmax, vmax + 16 * rows, -INFINITY);
  for (int b = 0; b < tiles; ++b) {
    const bool last = b == tiles - 1;
    score_rows(rows, q, kt + static_cast<std::size_t>(b) * kKeyTile * kHead, s + b * kKeyTile, ldp, vmax, last ? t0 : 0xFFFF,
               last ? t1 : 0xFFFF);
  }
  for (int r = 0; r < rows; ++r) inv[r] = exp_shifted_row_avx512(s + static_cast<std::size_t>(r) * ldp, T, max16(vmax + 16 * r));
  for (int j0 = 0; j0 < T; j0 += kKeyChunk)
    pv_rows(rows, s + j0, ldp, v + static_cast<std::size_t>(j0) * kHead, std::min(kKeyChunk, T - j0), o, j0 == 0);
}

// The same task with AVX2 + FMA (16 vector registers of 8 floats): 6-query x 16-key score tiles
// (each 32-key tile of the packed K in two halves), 6-query x 16-wide P.V tiles (the 64-wide head
// in four quarters). No mask registers or vscalefps: padding keys are blended to -inf before the
// max, and exp builds 2^n from the exponent bits after clamping the argument at -87.
template <int MR>
__attribute__((target("avx2,fma"), always_inline)) inline void score_tile8(const float* q, const float* kt, float* s, std::size_t lds,
                                                                          float* vmax, __m256 valid0, __m256 valid1) {
  __m256 a0[MR], a1[MR];
  for (int r = 0; r < MR; ++r) a0[r] = a1[r] = _mm256_setzero_ps();
  for (int c = 0; c < kHead; ++c) {
    const __m256 b0 = _mm256_loadu_ps(kt + c * kKeyTile), b1 = _mm256_loadu_ps(kt + c * kKeyTile + 8);
    for (int r = 0; r < MR; ++r) {
      const __m256 x = _mm256_broadcast_ss(q + r * kHead + c);
      a0[r] = _mm256_fmadd_ps(x, b0, a0[r]);
      a1[r] = _mm256_fmadd_ps(x, b1, a1[r]);
    }
  }
  const __m256 ninf = _mm256_set1_ps(-INFINITY);
  for (int r = 0; r < MR; ++r) {
    _mm256_storeu_ps(s + r * lds, a0[r]);
    _mm256_storeu_ps(s + r * lds + 8, a1[r]);
    __m256 m = _mm256_loadu_ps(vmax + 8 * r);
    m = _mm256_max_ps(m, _mm256_blendv_ps(ninf, a0[r], valid0));
    m = _mm256_max_ps(m, _mm256_blendv_ps(ninf, a1[r], valid1));
    _mm256_storeu_ps(vmax + 8 * r, m);
  }
}

template <int MR>
__attribute__((target("avx2,fma"), always_inline)) inline void pv_tile8(const float* p, std::size_t ldp, const float* v, int nj, float* o,
                                                                       bool first) {
  __m256 acc[MR][2];
  for (int r = 0; r < MR; ++r)
    for (int x = 0; x < 2; ++x) acc[r][x] = first ? _mm256_setzero_ps() : _mm256_loadu_ps(o + r * kHead + 8 * x);
  for (int j = 0; j < nj; ++j) {
    const __m256 b0 = _mm256_loadu_ps(v + j * kHead), b1 = _mm256_loadu_ps(v + j * kHead + 8);
    for (int r = 0; r < MR; ++r) {
      const __m256 x = _mm256_broadcast_ss(p + r * ldp + j);
      acc[r][0] = _mm256_fmadd_ps(x, b0, acc[r][0]);
      acc[r][1] = _mm256_fmadd_ps(x, b1, acc[r][1]);
    }
  }
  for (int r = 0; r < MR; ++r)
    for (int x = 0; x < 2; ++x) _mm256_storeu_ps(o + r * kHead + 8 * x, acc[r][x]);
}

__attribute__((target("avx2,fma"))) void score_rows8(int rows, const float* q, const float* kt, float* s, std::size_t lds, float* vmax,
                                                     __m256 valid0, __m256 valid1) {
  int r = 0;
  for (; r + 6 <= rows; r += 6) score_tile8<6>(q + r * kHead, kt, s + r * lds, lds, vmax + 8 * r, valid0, valid1);
#define FS_SCORE8(K) score_tile8<K>(q + r * kHead, kt, s + r * lds, lds, vmax + 8 * r, valid0, valid1)
  FS_ROW_TAIL(rows - r, FS_SCORE8)
#undef FS_SCORE8
}

__attribute__((target("avx2,fma"))) void pv_rows8(int rows, const float* p, std::size_t ldp, const float* v, int nj, float* o, bool first) {
  int r = 0;
  for (; r + 6 <= rows; r += 6) pv_tile8<6>(p + r * ldp, ldp, v, nj, o + r * kHead, first);
#define FS_PV8(K) pv_tile8<K>(p + r * ldp, ldp, v, nj, o + r * kHead, first)
  FS_ROW_TAIL(rows - r, FS_PV8)
#undef FS_PV8
}

#undef FS_ROW_TAIL

float max8(const float* v) {
  float l[8];
  std::memcpy(l, v, sizeof l);
  return *std::max_element(l, l + 8);
}

__attribute__((target("avx2,fma"))) void task_avx2(int T, int rows, const float* q, const float* kt, const float* v, float* s, std::size_t ldp, float* vmax, float* inv,
               float* o) {
  const int tiles = (T + kKeyTile - 1) / kKeyTile, tail = T - (tiles - 1) * kKeyTile;
  // Lane masks (sign bit set = valid key) of the four 8-key quarters of the last tile.
  float last[kKeyTile];
  for (int l = 0; l < kKeyTile; ++l) last[l] = l < tail ? -1.0f : 0.0f;
  const __m256 all = _mm256_set1_ps(-1.0f);
  std::fill(vmax, vmax + 8 * rows, -INFINITY);
  for (int b = 0; b < tiles; ++b)
    for (int half = 0; half < 2; ++half) {
      const bool is_last = b == tiles - 1;
      if (is_last && 16 * half >= tail) continue;  // only padding keys
      score_rows8(rows, q, kt + static_cast<std::size_t>(b) * kKeyTile * kHead + 16 * half, s + b * kKeyTile + 16 * half, ldp, vmax,
                  is_last ? _mm256_loadu_ps(last + 16 * half) : all, is_last ? _mm256_loadu_ps(last + 16 * half + 8) : all);
    }
  for (int r = 0; r < rows; ++r) inv[r] = exp_shifted_row_avx2(s + static_cast<std::size_t>(r) * ldp, T, max8(vmax + 8 * r));
  for (int quarter = 0; quarter < 4; ++quarter)
    for (int j0 = 0; j0 < T; j0 += kKeyChunk)
      pv_rows8(rows, s + j0, ldp, v + static_cast<std::size_t>(j0) * kHead + 16 * quarter, std::min(kKeyChunk, T - j0), o + 16 * quarter,
               j0 == 0);
}

FS_SIMD_WARNINGS_ON
#endif

}  // namespace


void attention(int T, int D, const float* qkv, float* out, AttentionWorkspace& ws, AttentionKernel kernel) {
  const bool avx512 = (kernel == AttentionKernel::Auto || kernel == AttentionKernel::Avx512) && simd_avx512_available();
  const bool avx2 = !avx512 && (kernel == AttentionKernel::Auto || kernel == AttentionKernel::Avx2) && simd_avx2_available();
  const bool simd = avx512 || avx2;
  const int heads = D / kHead;
  const int keys = simd ? (T + kKeyTile - 1) / kKeyTile * kKeyTile : T;  // padded to whole tiles
  const std::size_t kh = static_cast<std::size_t>(keys) * kHead, vh = static_cast<std::size_t>(T) * kHead;
  ws.k.resize(kh * static_cast<std::size_t>(heads));
  ws.v.resize(vh * static_cast<std::size_t>(heads));
  const int threads = std::max(1, omp_get_max_threads());
  const std::size_t per_thread = static_cast<std::size_t>(kQueryBlock) * (static_cast<std::size_t>(keys) + 2 * kHead + 16 + 1);
  ws.scratch.resize(per_thread * static_cast<std::size_t>(threads));
  const int blocks = (T + kQueryBlock - 1) / kQueryBlock, tasks = heads * blocks;
#pragma omp parallel num_threads(threads)
  {
#pragma omp for schedule(static)
    for (int h = 0; h < heads; ++h) pack_head(T, D, qkv, h, simd, ws.k.data() + kh * h, ws.v.data() + vh * h);
    float* s = ws.scratch.data() + per_thread * static_cast<std::size_t>(omp_get_thread_num());
    float* q = s + static_cast<std::size_t>(kQueryBlock) * keys;
    float* o = q + kQueryBlock * kHead;
    float* vmax = o + kQueryBlock * kHead;
    float* inv = vmax + kQueryBlock * 16;
#pragma omp for schedule(dynamic, 1)
    for (int task = 0; task < tasks; ++task) {
      const int h = task / blocks, r0 = (task % blocks) * kQueryBlock;
      const int rows = std::min(kQueryBlock, T - r0);
      pack_queries(r0, rows, D, qkv, h, q);
      const float* k = ws.k.data() + kh * h;
      const float* v = ws.v.data() + vh * h;
#if defined(__x86_64__)
      if (avx512)
        task_avx512(T, rows, q, k, v, s, static_cast<std::size_t>(keys), vmax, inv, o);
      else if (avx2)
        task_avx2(T, rows, q, k, v, s, static_cast<std::size_t>(keys), vmax, inv, o);
      else
#endif
        task_blas(T, rows, q, k, v, s, inv, o);
      for (int r = 0; r < rows; ++r) {
        float* dst = out + static_cast<std::size_t>(r0 + r) * D + h * kHead;
        for (int c = 0; c < kHead; ++c) dst[c] = o[r * kHead + c] * inv[r];
      }
    }
  }
}

}  // namespace frontier_seg

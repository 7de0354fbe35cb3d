#include "superpixels/fast_slico.hpp"

#include <algorithm>
#include <cstdint>
#include <limits>
#include <vector>

#include "common/simd_warnings.hpp"

#if defined(__x86_64__)
#include <immintrin.h>
#endif

namespace frontier_seg {

namespace {

// Pieces smaller than min_size are merged into the neighbouring segment met first (as SLIC does).
int enforce_connectivity(const std::vector<std::int32_t>& in, int W, int H, int min_size, std::vector<std::int32_t>& out) {
  const int N = W * H;
  out.assign(static_cast<std::size_t>(N), -1);
  std::vector<int> stack, members;
  stack.reserve(1024);
  int label = 0;
  const int dx4[4] = {-1, 0, 1, 0}, dy4[4] = {0, -1, 0, 1};
  for (int start = 0; start < N; ++start) {
    if (out[static_cast<std::size_t>(start)] >= 0) continue;
    const int src = in[static_cast<std::size_t>(start)];
    // An already-labelled neighbour to absorb a too-small piece.
    int adjacent = -1;
    {
      const int x = start % W, y = start / W;
      for (int k = 0; k < 4; ++k) {
        const int xx = x + dx4[k], yy = y + dy4[k];
        if (xx >= 0 && xx < W && yy >= 0 && yy < H && out[static_cast<std::size_t>(yy * W + xx)] >= 0)
          adjacent = out[static_cast<std::size_t>(yy * W + xx)];
      }
    }
    members.clear();
    stack.clear();
    stack.push_back(start);
    out[static_cast<std::size_t>(start)] = label;
    while (!stack.empty()) {
      const int p = stack.back();
      stack.pop_back();
      members.push_back(p);
      const int x = p % W, y = p / W;
      for (int k = 0; k < 4; ++k) {
        const int xx = x + dx4[k], yy = y + dy4[k];
        if (xx < 0 || xx >= W || yy < 0 || yy >= H) continue;
        const int q = yy * W + xx;
        if (out[static_cast<std::size_t>(q)] < 0 && in[static_cast<std::size_t>(q)] == src) {
          out[static_cast<std::size_t>(q)] = label;
          stack.push_back(q);
        }
      }
    }
    if (static_cast<int>(members.size()) < min_size && adjacent >= 0) {
      for (int p : members) out[static_cast<std::size_t>(p)] = adjacent;
    } else {
      ++label;
    }
  }
  return label;
}

}  // namespace

// The assignment is most of SLICO's time, and its rows are short (2S+1 = 61 pixels at region size
// 30): a vectorised loop left up to 15 of them to its scalar epilogue. The intrinsic kernels below
// run every row in whole vectors with masked tails. 512^2 CamVid frames, one thread, side by side
// in one process: SLICO 26.8 ms with the compiler-vectorised per-row loop, 16.5 ms with the AVX2
// kernel, 14.7 ms with the AVX-512 one; labels bitwise identical on 32 of 32 frames. Contraction is
// off everywhere: GCC fuses intrinsic multiply-adds into FMA where the target has it (AVX-512 and
// -march=native builds), and fused distances round differently (32 of 32 frames got other labels).
namespace {
FS_SIMD_WARNINGS_OFF

FS_NO_CONTRACT void assign_band_plain(const std::uint8_t* L, const std::uint8_t* A, const std::uint8_t* B, int W, int ya, int yb, int S,
                                      const SlicCentre* c, int K, const float* inv_ml, float inv_s2, float* dist, std::int32_t* label, float* dlab) {
  FS_NO_CONTRACT_BODY
  for (int k = 0; k < K; ++k) {
    const SlicCentre& ck = c[k];
    const int y0 = std::max(ya, static_cast<int>(ck.y) - S), y1 = std::min(yb, static_cast<int>(ck.y) + S + 1);
    const int x0 = std::max(0, static_cast<int>(ck.x) - S), x1 = std::min(W, static_cast<int>(ck.x) + S + 1);
    for (int y = y0; y < y1; ++y) {
      const float dy = y - ck.y, dy2 = dy * dy;
      for (int x = x0; x < x1; ++x) {
        const std::size_t i = static_cast<std::size_t>(y) * W + x;
        const float dl = L[i] - ck.l, da = A[i] - ck.a, db = B[i] - ck.b;
        const float dc = dl * dl + da * da + db * db;
        const float dx = static_cast<float>(x) - ck.x;
        const float d = dc * inv_ml[k] + (dx * dx + dy2) * inv_s2;
        if (d < dist[i]) {
          dist[i] = d;
          label[i] = k;
          dlab[i] = dc;
        }
      }
    }
  }
}

#if defined(__x86_64__)
// 8 / 16 bytes as floats.
__attribute__((target("avx2"), always_inline)) inline __m256 load8(const std::uint8_t* p) {
  return _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(p))));
}
__attribute__((target("avx512f"), always_inline)) inline __m512 load16(const std::uint8_t* p) {
  return _mm512_cvtepi32_ps(_mm512_cvtepu8_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p))));
}

__attribute__((target("avx2"))) FS_NO_CONTRACT void assign_band_avx2(const std::uint8_t* L, const std::uint8_t* A, const std::uint8_t* B, int W,
                                                                     int ya, int yb, int S, const SlicCentre* c, int K, const float* inv_ml,
                                                                     float inv_s2, float* dist, std::int32_t* label, float* dlab) {
  FS_NO_CONTRACT_BODY
  const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  const __m256 lanef = _mm256_setr_ps(0, 1, 2, 3, 4, 5, 6, 7);
  const __m256 s2 = _mm256_set1_ps(inv_s2);
  for (int k = 0; k < K; ++k) {
    const SlicCentre& ck = c[k];
    const int y0 = std::max(ya, static_cast<int>(ck.y) - S), y1 = std::min(yb, static_cast<int>(ck.y) + S + 1);
    const int x0 = std::max(0, static_cast<int>(ck.x) - S), x1 = std::min(W, static_cast<int>(ck.x) + S + 1);
    const __m256 cl = _mm256_set1_ps(ck.l), ca = _mm256_set1_ps(ck.a), cb = _mm256_set1_ps(ck.b), cx = _mm256_set1_ps(ck.x);
    const __m256 iml = _mm256_set1_ps(inv_ml[k]);
    const __m256i vk = _mm256_set1_epi32(k);
    for (int y = y0; y < y1; ++y) {
      const float dy = y - ck.y;
      const __m256 dy2 = _mm256_set1_ps(dy * dy);
      for (int x = x0; x < x1; x += 8) {
        const std::size_t i = static_cast<std::size_t>(y) * W + x;
        const __m256i valid = _mm256_cmpgt_epi32(_mm256_set1_epi32(x1 - x), lane);
        const __m256 dl = _mm256_sub_ps(load8(L + i), cl), da = _mm256_sub_ps(load8(A + i), ca), db = _mm256_sub_ps(load8(B + i), cb);
        const __m256 dc = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(dl, dl), _mm256_mul_ps(da, da)), _mm256_mul_ps(db, db));
        const __m256 dx = _mm256_sub_ps(_mm256_add_ps(_mm256_set1_ps(static_cast<float>(x)), lanef), cx);
        const __m256 d = _mm256_add_ps(_mm256_mul_ps(dc, iml), _mm256_mul_ps(_mm256_add_ps(_mm256_mul_ps(dx, dx), dy2), s2));
        const __m256i nearer = _mm256_and_si256(_mm256_castps_si256(_mm256_cmp_ps(d, _mm256_maskload_ps(dist + i, valid), _CMP_LT_OQ)), valid);
        _mm256_maskstore_ps(dist + i, nearer, d);
        _mm256_maskstore_epi32(label + i, nearer, vk);
        _mm256_maskstore_ps(dlab + i, nearer, dc);
      }
    }
  }
}

__attribute__((target("avx512f"))) FS_NO_CONTRACT void assign_band_avx512(const std::uint8_t* L, const std::uint8_t* A, const std::uint8_t* B, int W,
                                                                          int ya, int yb, int S, const SlicCentre* c, int K, const float* inv_ml,
                                                                          float inv_s2, float* dist, std::int32_t* label, float* dlab) {
  FS_NO_CONTRACT_BODY
  const __m512 lanef = _mm512_setr_ps(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  const __m512 s2 = _mm512_set1_ps(inv_s2);
  for (int k = 0; k < K; ++k) {
    const SlicCentre& ck = c[k];
    const int y0 = std::max(ya, static_cast<int>(ck.y) - S), y1 = std::min(yb, static_cast<int>(ck.y) + S + 1);
    const int x0 = std::max(0, static_cast<int>(ck.x) - S), x1 = std::min(W, static_cast<int>(ck.x) + S + 1);
    const __m512 cl = _mm512_set1_ps(ck.l), ca = _mm512_set1_ps(ck.a), cb = _mm512_set1_ps(ck.b), cx = _mm512_set1_ps(ck.x);
    const __m512 iml = _mm512_set1_ps(inv_ml[k]);
    const __m512i vk = _mm512_set1_epi32(k);
    for (int y = y0; y < y1; ++y) {
      const float dy = y - ck.y;
      const __m512 dy2 = _mm512_set1_ps(dy * dy);
      for (int x = x0; x < x1; x += 16) {
        const std::size_t i = static_cast<std::size_t>(y) * W + x;
        const __mmask16 valid = x1 - x >= 16 ? static_cast<__mmask16>(0xFFFF) : static_cast<__mmask16>((1u << (x1 - x)) - 1);
        const __m512 dl = _mm512_sub_ps(load16(L + i), cl), da = _mm512_sub_ps(load16(A + i), ca), db = _mm512_sub_ps(load16(B + i), cb);
        const __m512 dc = _mm512_add_ps(_mm512_add_ps(_mm512_mul_ps(dl, dl), _mm512_mul_ps(da, da)), _mm512_mul_ps(db, db));
        const __m512 dx = _mm512_sub_ps(_mm512_add_ps(_mm512_set1_ps(static_cast<float>(x)), lanef), cx);
        const __m512 d = _mm512_add_ps(_mm512_mul_ps(dc, iml), _mm512_mul_ps(_mm512_add_ps(_mm512_mul_ps(dx, dx), dy2), s2));
        const __mmask16 nearer = _mm512_mask_cmp_ps_mask(valid, d, _mm512_maskz_loadu_ps(valid, dist + i), _CMP_LT_OQ);
        _mm512_mask_storeu_ps(dist + i, nearer, d);
        _mm512_mask_storeu_epi32(label + i, nearer, vk);
        _mm512_mask_storeu_ps(dlab + i, nearer, dc);
      }
    }
  }
}

#endif
FS_SIMD_WARNINGS_ON
}  // namespace

void assign_band(const std::uint8_t* L, const std::uint8_t* A, const std::uint8_t* B, int W, int ya, int yb, int S, const SlicCentre* c, int K,
                 const float* inv_ml, float inv_s2, float* dist, std::int32_t* label, float* dlab, SlicKernel kernel) {
#if defined(__x86_64__)
  if (kernel == SlicKernel::best) {
    static const SlicKernel best = __builtin_cpu_supports("avx512f") ? SlicKernel::avx512
                                   : __builtin_cpu_supports("avx2")  ? SlicKernel::avx2
                                                                     : SlicKernel::plain;
    kernel = best;
  }
  switch (kernel) {
    case SlicKernel::avx512:
      return assign_band_avx512(L, A, B, W, ya, yb, S, c, K, inv_ml, inv_s2, dist, label, dlab);
    case SlicKernel::avx2:
      return assign_band_avx2(L, A, B, W, ya, yb, S, c, K, inv_ml, inv_s2, dist, label, dlab);
    default:
      break;
  }
#endif
  assign_band_plain(L, A, B, W, ya, yb, S, c, K, inv_ml, inv_s2, dist, label, dlab);
}

cv::Mat fast_slico(const cv::Mat& lab, int S, int iterations, int min_element_percent, int& n_out) {
  CV_Assert(lab.type() == CV_8UC3 && S > 0);
  const int W = lab.cols, H = lab.rows;
  const std::size_t N = static_cast<std::size_t>(W) * H;
  std::vector<std::uint8_t> L(N + kSlicPad), A(N + kSlicPad), B(N + kSlicPad);
  for (int y = 0; y < H; ++y) {
    const cv::Vec3b* r = lab.ptr<cv::Vec3b>(y);
    for (int x = 0; x < W; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * W + x;
      L[i] = r[x][0];
      A[i] = r[x][1];
      B[i] = r[x][2];
    }
  }
  // Seeds on a grid of step S, moved to the lowest colour gradient in their 3x3 neighbourhood.
  std::vector<SlicCentre> c;
  auto grad = [&](int x, int y) {
    auto at = [&](int xx, int yy) {
      return static_cast<std::size_t>(std::clamp(yy, 0, H - 1)) * W + static_cast<std::size_t>(std::clamp(xx, 0, W - 1));
    };
    int g = 0;
    const std::size_t r = at(x + 1, y), l = at(x - 1, y), d = at(x, y + 1), u = at(x, y - 1);
    for (const auto* ch : {&L, &A, &B}) {
      const int gx = (*ch)[r] - (*ch)[l], gy = (*ch)[d] - (*ch)[u];
      g += gx * gx + gy * gy;
    }
    return g;
  };
  const int nx = std::max(1, (W + S / 2) / S), ny = std::max(1, (H + S / 2) / S);
  const float sx = static_cast<float>(W) / nx, sy = static_cast<float>(H) / ny;
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      int bx = static_cast<int>(sx * (i + 0.5f)), by = static_cast<int>(sy * (j + 0.5f));
      int best = grad(bx, by), px = bx, py = by;
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int xx = std::clamp(px + dx, 0, W - 1), yy = std::clamp(py + dy, 0, H - 1);
          const int g = grad(xx, yy);
          if (g < best) {
            best = g;
            bx = xx;
            by = yy;
          }
        }
      const std::size_t k = static_cast<std::size_t>(by) * W + bx;
      c.push_back({static_cast<float>(L[k]), static_cast<float>(A[k]), static_cast<float>(B[k]), static_cast<float>(bx), static_cast<float>(by)});
    }
  const int K = static_cast<int>(c.size());
  std::vector<float> maxlab(static_cast<std::size_t>(K), 10.0f * 10.0f);  // SLICO's adaptive colour normaliser
  const float inv_s2 = 1.0f / (static_cast<float>(S) * S);
  std::vector<std::int32_t> label(N, 0);
  std::vector<float> dist(N), dlab(N);
  for (int it = 0; it < iterations; ++it) {
    std::fill(dist.begin(), dist.end(), std::numeric_limits<float>::max());
    std::vector<float> inv_ml(static_cast<std::size_t>(K));
    for (int k = 0; k < K; ++k) inv_ml[static_cast<std::size_t>(k)] = 1.0f / std::max(maxlab[static_cast<std::size_t>(k)], 1e-3f);
    // Assignment: each centre scans its 2S x 2S window. Threads own bands of image rows and visit
    // the centres in the same order, so the result does not depend on the thread count.
    const int band = 16;
    const int bands = (H + band - 1) / band;
#pragma omp parallel for schedule(dynamic, 1)
    for (int bi = 0; bi < bands; ++bi) {
      const int ya = bi * band, yb = std::min(H, ya + band);
      assign_band(L.data(), A.data(), B.data(), W, ya, yb, S, c.data(), K, inv_ml.data(), inv_s2, dist.data(), label.data(), dlab.data());
    }
    // Update centres and the per-cluster maximum colour distance: partial sums per band of rows
    // (fixed bands, added in band order, so the thread count does not change the result).
    const std::size_t Ku = static_cast<std::size_t>(K);
    std::vector<double> part(static_cast<std::size_t>(bands) * Ku * 6, 0.0);
    std::vector<float> part_max(static_cast<std::size_t>(bands) * Ku, 1.0f);
#pragma omp parallel for schedule(static)
    for (int bi = 0; bi < bands; ++bi) {
      double* ps = part.data() + static_cast<std::size_t>(bi) * Ku * 6;
      float* pm = part_max.data() + static_cast<std::size_t>(bi) * Ku;
      // A row's runs of one label are summed in integers first: per-pixel adds into q were a
      // dependency chain through memory (neighbours share a label) and took ~10 of SLICO's 26 ms
      // at 512^2 on one core; with the runs, 22 ms against 26 (median of 5 alternating runs, a
      // CamVid frame). The sums are integers either way, exact in double: same centres, same labels.
      for (int y = bi * band; y < std::min(H, (bi + 1) * band); ++y) {
        const std::size_t row = static_cast<std::size_t>(y) * W;
        const std::int32_t* lr = label.data() + row;
        const float* dr = dlab.data() + row;
        for (int x = 0; x < W;) {
          const std::int32_t k = lr[x];
          const int x0 = x;
          std::int64_t sl = 0, sa = 0, sb = 0;
          float mx = pm[k];
          for (; x < W && lr[x] == k; ++x) {
            sl += L[row + x];
            sa += A[row + x];
            sb += B[row + x];
            mx = std::max(mx, dr[x]);
          }
          const std::int64_t n = x - x0;
          double* q = ps + static_cast<std::size_t>(k) * 6;
          q[0] += static_cast<double>(sl);
          q[1] += static_cast<double>(sa);
          q[2] += static_cast<double>(sb);
          q[3] += static_cast<double>(n * (x0 + x - 1) / 2);
          q[4] += static_cast<double>(n * y);
          q[5] += static_cast<double>(n);
          pm[k] = mx;
        }
      }
    }
    // Band 0 accumulates the others, in band order: its rows become the totals.
    std::fill(maxlab.begin(), maxlab.end(), 1.0f);
    for (int bi = 0; bi < bands; ++bi) {
      const std::size_t o = static_cast<std::size_t>(bi) * Ku;
      if (bi > 0)
        for (std::size_t j = 0; j < Ku * 6; ++j) part[j] += part[o * 6 + j];
      for (std::size_t k = 0; k < Ku; ++k) maxlab[k] = std::max(maxlab[k], part_max[o + k]);
    }
    for (std::size_t k = 0; k < Ku; ++k) {
      const double* q = part.data() + k * 6;  // sum L, A, B, x, y; count
      if (q[5] == 0) continue;
      c[k] = {static_cast<float>(q[0] / q[5]), static_cast<float>(q[1] / q[5]), static_cast<float>(q[2] / q[5]), static_cast<float>(q[3] / q[5]),
              static_cast<float>(q[4] / q[5])};
    }
  }
  const int min_size = std::max(1, S * S * min_element_percent / 100);
  std::vector<std::int32_t> conn;
  n_out = enforce_connectivity(label, W, H, min_element_percent > 0 ? min_size : 1, conn);
  cv::Mat out(H, W, CV_32S);
  std::copy(conn.begin(), conn.end(), out.ptr<std::int32_t>());
  return out;
}

}  // namespace frontier_seg

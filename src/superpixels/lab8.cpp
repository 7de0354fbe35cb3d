#include "superpixels/lab8.hpp"

#include <algorithm>
#include <climits>  // softfloat.hpp uses UCHAR_MAX etc. without including it
#include <opencv2/core/softfloat.hpp>

#include "common/simd_warnings.hpp"

#if defined(__x86_64__)
#include <immintrin.h>
#endif

namespace frontier_seg {

namespace {

// OpenCV's fixed point: XYZ coefficients in 12 bits, the linearised channels in 8 + 3 bits, the
// cube-root table's output in 15 bits. The tables are computed with OpenCV's own soft floating
// point, in the order of operations its tables use, so that every entry rounds as there.
constexpr int kXyzShift = 12, kGammaShift = 3, kLabShift2 = kXyzShift + kGammaShift;
constexpr int kCbrtSize = 256 * 3 / 2 * (1 << kGammaShift);  // X, Y, Z < 1.5 after white scaling

struct Tables {
  int lin[256];        // the 8-bit value, sRGB-decoded, in 8 + 3 bits
  int coef[3][3];      // [X/Xn, Y/Yn, Z/Zn][channel B, G, R] in 12 bits
  int cbrt[kCbrtSize];  // CIELAB's f() of X/Xn (etc.) in 15 bits; 32-bit entries for the gathers

  Tables() {
    using cv::softdouble;
    using cv::softfloat;
    const softfloat f255(255);
    // sRGB decoding (IEC 61966-2-1) of v / 255, scaled to 8 + 3 bits.
    const softdouble threshold = softdouble(809) / softdouble(20000), low_scale = softdouble(323) / softdouble(25),
                     power = softdouble(12) / softdouble(5), shift = softdouble(11) / softdouble(200);
    const softfloat gamma_scale(255 * (1 << kGammaShift));
    for (int v = 0; v < 256; ++v) {
      const softdouble x = softfloat(v) / f255;
      const softfloat g = x <= threshold ? x / low_scale : cv::pow((x + shift) / (softdouble::one() + shift), power);
      lin[v] = cvRound(gamma_scale * g);
    }
    // sRGB -> XYZ (D65), each row divided by the white point's component: X/Xn, Y/Yn, Z/Zn.
    const softdouble m[9] = {softdouble::fromRaw(0x3fda65a14488c60d), softdouble::fromRaw(0x3fd6e297396d0918),
                             softdouble::fromRaw(0x3fc71819d2391d58), softdouble::fromRaw(0x3fcb38cda6e75ff6),
                             softdouble::fromRaw(0x3fe6e297396d0918), softdouble::fromRaw(0x3fb279aae6c8f755),
                             softdouble::fromRaw(0x3f93cc4ac6cdaf4b), softdouble::fromRaw(0x3fbe836eb4e98138),
                             softdouble::fromRaw(0x3fee68427418d691)};  // 0.412453 0.357580 0.180423 / ...
    const softdouble white[3] = {softdouble::fromRaw(0x3fee6a22b3892ee8), softdouble::one(),
                                 softdouble::fromRaw(0x3ff16b8950763a19)};  // 0.950456, 1, 1.088754
    const softdouble one_shift(1 << kXyzShift);
    for (int row = 0; row < 3; ++row)
      for (int rgb = 0; rgb < 3; ++rgb) coef[row][2 - rgb] = cvRound(one_shift * m[row * 3 + rgb] / white[row]);
    // f(t) of CIELAB: the cube root above (6/29)^3, the linear part below, scaled to 15 bits.
    const softfloat lthresh = softfloat(216) / softfloat(24389), lscale = softfloat(841) / softfloat(108),
                    lbias = softfloat(16) / softfloat(116);
    const softfloat step = softfloat::one() / (f255 * softfloat(1 << kGammaShift)), out_scale(1 << kLabShift2);
    for (int i = 0; i < kCbrtSize; ++i) {
      const softfloat t = step * softfloat(i);
      cbrt[i] = cvRound(out_scale * (t < lthresh ? cv::mulAdd(t, lscale, lbias) : cv::cbrt(t)));
    }
  }
};

const Tables& tables() {
  static const Tables t;
  return t;
}

inline std::uint8_t sat8(int v) { return static_cast<std::uint8_t>(std::clamp(v, 0, 255)); }

constexpr int kHalf = 1 << (kXyzShift - 1), kHalf2 = 1 << (kLabShift2 - 1);
constexpr int kLScale = (116 * 255 + 50) / 100, kLShift = -((16 * 255 * (1 << kLabShift2) + 50) / 100);
constexpr int kAbShift = 128 * (1 << kLabShift2) + kHalf2;

void convert(std::size_t n, const std::uint8_t* bgr, std::uint8_t* lab, const Tables& t) {
  for (std::size_t i = 0; i < n; ++i) {
    const int b = t.lin[bgr[3 * i]], g = t.lin[bgr[3 * i + 1]], r = t.lin[bgr[3 * i + 2]];
    int f[3];
    for (int row = 0; row < 3; ++row) f[row] = t.cbrt[(b * t.coef[row][0] + g * t.coef[row][1] + r * t.coef[row][2] + kHalf) >> kXyzShift];
    const int fx = f[0], fy = f[1], fz = f[2];
    lab[3 * i] = sat8((kLScale * fy + kLShift + kHalf2) >> kLabShift2);
    lab[3 * i + 1] = sat8((500 * (fx - fy) + kAbShift) >> kLabShift2);
    lab[3 * i + 2] = sat8((200 * (fy - fz) + kAbShift) >> kLabShift2);
  }
}

#if defined(__x86_64__)
FS_SIMD_WARNINGS_OFF

// Eight pixels a step, the table reads as AVX2 gathers: 0.69-0.75 ms per 512^2 frame here
// against 1.7-1.8 ms for the scalar loop and 0.61-0.80 ms for OpenCV's own vector code (an
// AVX-512 version, 16 pixels a step, read 0.63 ms: not worth a second copy). The pixels' 24 bytes
// are read as 32 and the stores write 4 bytes past the eighth pixel, so the loop leaves at least
// the last three pixels to the scalar loop.
__attribute__((target("avx2"))) std::size_t convert_avx2(std::size_t n, const std::uint8_t* bgr, std::uint8_t* lab, const Tables& t) {
  const __m256i spread = _mm256_setr_epi32(0, 1, 2, 3, 3, 4, 5, 6), byte = _mm256_set1_epi32(0xFF);
  const __m256i unpack3 = _mm256_broadcastsi128_si256(_mm_setr_epi8(0, 1, 2, -1, 3, 4, 5, -1, 6, 7, 8, -1, 9, 10, 11, -1));
  __m256i c[3][3];
  for (int row = 0; row < 3; ++row)
    for (int ch = 0; ch < 3; ++ch) c[row][ch] = _mm256_set1_epi32(t.coef[row][ch]);
  const __m256i half = _mm256_set1_epi32(kHalf), l_scale = _mm256_set1_epi32(kLScale), l_shift = _mm256_set1_epi32(kLShift + kHalf2),
                ab_shift = _mm256_set1_epi32(kAbShift), k500 = _mm256_set1_epi32(500), k200 = _mm256_set1_epi32(200),
                zero = _mm256_setzero_si256(), k255 = _mm256_set1_epi32(255);
  const __m256i pack3 = _mm256_setr_epi8(0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14, -1, -1, -1, -1, 0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14, -1, -1, -1, -1);
  std::size_t i = 0;
  for (; i + 11 <= n; i += 8) {
    const __m256i raw = _mm256_permutevar8x32_epi32(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(bgr + 3 * i)), spread);
    const __m256i px = _mm256_shuffle_epi8(raw, unpack3);
    const __m256i v[3] = {_mm256_and_si256(px, byte), _mm256_and_si256(_mm256_srli_epi32(px, 8), byte),
                          _mm256_and_si256(_mm256_srli_epi32(px, 16), byte)};
    __m256i lin[3], f[3];
    for (int ch = 0; ch < 3; ++ch) lin[ch] = _mm256_i32gather_epi32(t.lin, v[ch], 4);
    for (int row = 0; row < 3; ++row) {
      __m256i s = _mm256_add_epi32(_mm256_mullo_epi32(lin[0], c[row][0]), _mm256_mullo_epi32(lin[1], c[row][1]));
      s = _mm256_add_epi32(_mm256_add_epi32(s, _mm256_mullo_epi32(lin[2], c[row][2])), half);
      f[row] = _mm256_i32gather_epi32(t.cbrt, _mm256_srli_epi32(s, kXyzShift), 4);
    }
    const __m256i L = _mm256_srai_epi32(_mm256_add_epi32(_mm256_mullo_epi32(f[1], l_scale), l_shift), kLabShift2);
    const __m256i A = _mm256_srai_epi32(_mm256_add_epi32(_mm256_mullo_epi32(_mm256_sub_epi32(f[0], f[1]), k500), ab_shift), kLabShift2);
    const __m256i B = _mm256_srai_epi32(_mm256_add_epi32(_mm256_mullo_epi32(_mm256_sub_epi32(f[1], f[2]), k200), ab_shift), kLabShift2);
    // L | a << 8 | b << 16 in each lane, the lanes' first three bytes packed to 12 per half and
    // stored as two 16-byte writes (each one's last 4 bytes are overwritten after it).
    const __m256i lab32 = _mm256_or_si256(_mm256_min_epi32(_mm256_max_epi32(L, zero), k255),
                                          _mm256_or_si256(_mm256_slli_epi32(_mm256_min_epi32(_mm256_max_epi32(A, zero), k255), 8),
                                                          _mm256_slli_epi32(_mm256_min_epi32(_mm256_max_epi32(B, zero), k255), 16)));
    const __m256i packed = _mm256_shuffle_epi8(lab32, pack3);
    _mm_storeu_si128(reinterpret_cast<__m128i*>(lab + 3 * i), _mm256_castsi256_si128(packed));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(lab + 3 * i + 12), _mm256_extracti128_si256(packed, 1));
  }
  return i;
}

FS_SIMD_WARNINGS_ON
#endif

}  // namespace

bool bgr8_to_lab8_has_vector_path() {
#if defined(__x86_64__)
  static const bool avx2 = __builtin_cpu_supports("avx2");
  return avx2;
#else
  return false;
#endif
}

void bgr8_to_lab8(std::size_t n, const std::uint8_t* bgr, std::uint8_t* lab, bool vector) {
  const Tables& t = tables();
  std::size_t done = 0;
#if defined(__x86_64__)
  if (vector && bgr8_to_lab8_has_vector_path()) done = convert_avx2(n, bgr, lab, t);
#else
  (void)vector;
#endif
  convert(n - done, bgr + 3 * done, lab + 3 * done, t);
}

}  // namespace frontier_seg

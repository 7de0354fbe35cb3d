#pragma once
// GCC 12's AVX-512 headers seed reductions, roundscale and scalef with _mm512_undefined_ps(),
// which -Wuninitialized reports at every inlined use (a known false positive). Bracket intrinsic
// code with these two.
#if defined(__GNUC__) && !defined(__clang__)
#define FS_SIMD_WARNINGS_OFF                                     \
  _Pragma("GCC diagnostic push") _Pragma("GCC diagnostic ignored \"-Wuninitialized\"") \
      _Pragma("GCC diagnostic ignored \"-Wmaybe-uninitialized\"")
#define FS_SIMD_WARNINGS_ON _Pragma("GCC diagnostic pop")
#else
#define FS_SIMD_WARNINGS_OFF
#define FS_SIMD_WARNINGS_ON
#endif

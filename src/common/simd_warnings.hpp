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

// Floating-point contraction off for one function: GCC fuses a multiply and an add (intrinsic ones
// too) into an FMA wherever the target has FMA, which rounds differently from the plain path. Put
// FS_NO_CONTRACT before the function and FS_NO_CONTRACT_BODY first in its body (clang's form).
#if defined(__clang__)
#define FS_NO_CONTRACT
#define FS_NO_CONTRACT_BODY _Pragma("clang fp contract(off)")
#elif defined(__GNUC__)
#define FS_NO_CONTRACT __attribute__((optimize("fp-contract=off")))
#define FS_NO_CONTRACT_BODY
#else
#define FS_NO_CONTRACT
#define FS_NO_CONTRACT_BODY
#endif

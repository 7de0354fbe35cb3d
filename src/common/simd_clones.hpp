#pragma once
// Run-time ISA dispatch of plain loops: on x86-64 GCC compiles the function once per listed level
// and the loader picks the best the CPU has. Elsewhere (aarch64: a robot's Jetson or Raspberry Pi)
// the target names do not exist, and the one generic build, vectorised for the baseline ISA, is
// all there is.
#if defined(__x86_64__)
#define FS_CLONES_AVX512_AVX2 __attribute__((target_clones("avx512f", "avx2", "default")))
#define FS_CLONES_AVX2 __attribute__((target_clones("avx2", "default")))
#define FS_CLONES_X86_64_V4 __attribute__((target_clones("arch=x86-64-v4", "default")))
#else
#define FS_CLONES_AVX512_AVX2
#define FS_CLONES_AVX2
#define FS_CLONES_X86_64_V4
#endif

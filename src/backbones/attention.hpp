#pragma once
// Multi-head self-attention of the ViT forward (heads 64 wide, as every DINOv2 size has).
#include <cstddef>
#include <vector>

namespace frontier_seg {

/// Buffers reused across calls (and layers), so a forward does not page-fault fresh memory
/// for every layer: per-head copies of K and V, and per-thread score blocks.
struct AttentionWorkspace {
  std::vector<float> k, v, scratch;
};

/// Which implementation `attention` runs. Auto takes the AVX-512 kernels where the CPU has them,
/// else the AVX2+FMA kernels, else the portable path over OpenBLAS. Avx512 / Avx2 ask for one
/// kernel set (the OpenBLAS path where the CPU lacks it); Blas forces the portable path.
enum class AttentionKernel { Auto, Blas, Avx2, Avx512 };

/// Whether the AVX-512 / AVX2 kernels can run: simd_avx512_available() / simd_avx2_available()
/// (vec_math.hpp).

/// out (T x D) = softmax(Q K^T / 8) V per head, heads = D / 64 in 64-wide column blocks.
/// qkv: T x 3D projections (q | k | v, row-major). Each head's K and V are copied out once per
/// call (OpenBLAS would repack them for every block of queries). D must be a multiple of 64.
void attention(int T, int D, const float* qkv, float* out, AttentionWorkspace& ws,
               AttentionKernel kernel = AttentionKernel::Auto);

}  // namespace frontier_seg

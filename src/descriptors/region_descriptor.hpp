#pragma once
// Final region descriptors from pooled features plus the frame's global tokens.
#include <cstddef>
#include <cstdint>

#include "frontier_seg/params.hpp"

namespace frontier_seg {

/// Global tokens of one frame (pointers into the frame's FeatureMap; may be null / zero).
struct GlobalTokens {
  const float* cls = nullptr;        ///< D floats or null
  const float* registers = nullptr;  ///< R x D floats or null
  int n_registers = 0;
};

/// out[i] = blend of the pooled feature p_i, the register read-out attn(p_i) = sum_r softmax_r(
/// p_i . reg_r / (T sqrt(D))) reg_r, and the CLS token, weighted (1 - w_r - w_c, w_r, w_c) after
/// L2-normalising each part; the result is L2-normalised again. Weights of absent tokens fall to
/// the pooled part. With normalize == false the parts are blended as they are. channel_scale
/// (D floats, or null for 1 each) multiplies the pooled features and the CLS token first: the
/// per-part weights of DescriptorParams::layer_weights, spread over their channels.
/// pooled, out: n x D (may alias).
void finalize_descriptors(std::size_t n, int D, const float* pooled, const GlobalTokens& tokens,
                          const DescriptorParams& params, bool normalize, float* out, const float* channel_scale = nullptr);

/// Pixel-weighted mean of rows: out[m] = sum_{i: group[i]==m} pixels[i] * in[i] / sum pixels.
/// This is exactly the masked average pooling over the union of the grouped segments, because
/// pooling is linear in the mask. in: n x D, out: m x D.
void merge_pooled(std::size_t n, int D, const float* in, const std::uint32_t* pixels,
                  const std::int32_t* group, int m, float* out);

void l2_normalize_rows(std::size_t n, int D, float* x);

}  // namespace frontier_seg

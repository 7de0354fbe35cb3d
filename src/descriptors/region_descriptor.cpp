#include "descriptors/region_descriptor.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

namespace frontier_seg {

static void normalize_into(const float* in, int D, float* out) {
  double s = 0;
  for (int c = 0; c < D; ++c) s += static_cast<double>(in[c]) * in[c];
  const float inv = s > 0 ? static_cast<float>(1.0 / std::sqrt(s)) : 0.0f;
  for (int c = 0; c < D; ++c) out[c] = in[c] * inv;
}

void l2_normalize_rows(std::size_t n, int D, float* x) {
  for (std::size_t i = 0; i < n; ++i) normalize_into(x + i * static_cast<std::size_t>(D), D, x + i * static_cast<std::size_t>(D));
}

void finalize_descriptors(std::size_t n, int D, const float* pooled, const GlobalTokens& tokens,
                          const DescriptorParams& params, bool normalize, float* out, const float* channel_scale) {
  const std::size_t d = static_cast<std::size_t>(D);
  const bool has_reg = tokens.registers && tokens.n_registers > 0 && params.register_weight != 0.0f;
  const bool has_cls = tokens.cls && params.cls_weight != 0.0f;
  const float wr = has_reg ? params.register_weight : 0.0f;
  const float wc = has_cls ? params.cls_weight : 0.0f;
  const float wp = 1.0f - wr - wc;
  std::vector<float> cls_n(d);
  if (has_cls) {
    std::copy(tokens.cls, tokens.cls + d, cls_n.begin());
    if (channel_scale)
      for (std::size_t c = 0; c < d; ++c) cls_n[c] *= channel_scale[c];
    if (normalize) normalize_into(cls_n.data(), D, cls_n.data());
  }
  const int R = tokens.n_registers;
  const double scale = 1.0 / (std::max(params.attention_temperature, 1e-6f) * std::sqrt(static_cast<double>(D)));
#pragma omp parallel
  {
    std::vector<float> p(d), r(d), s(channel_scale ? d : 0);
    std::vector<double> logits(static_cast<std::size_t>(std::max(R, 1)));
#pragma omp for schedule(static)
    for (long long ii = 0; ii < static_cast<long long>(n); ++ii) {
      const std::size_t i = static_cast<std::size_t>(ii);
      const float* q = pooled + i * d;
      if (channel_scale) {
        for (std::size_t c = 0; c < d; ++c) s[c] = q[c] * channel_scale[c];
        q = s.data();
      }
      std::fill(r.begin(), r.end(), 0.0f);
      if (has_reg) {
        double mx = -1e300;
        for (int k = 0; k < R; ++k) {
          const float* reg = tokens.registers + static_cast<std::size_t>(k) * d;
          double dot = 0;
          for (std::size_t c = 0; c < d; ++c) dot += static_cast<double>(q[c]) * reg[c];
          logits[static_cast<std::size_t>(k)] = dot * scale;
          mx = std::max(mx, logits[static_cast<std::size_t>(k)]);
        }
        double z = 0;
        for (int k = 0; k < R; ++k) z += (logits[static_cast<std::size_t>(k)] = std::exp(logits[static_cast<std::size_t>(k)] - mx));
        for (int k = 0; k < R; ++k) {
          const float a = static_cast<float>(logits[static_cast<std::size_t>(k)] / z);
          const float* reg = tokens.registers + static_cast<std::size_t>(k) * d;
          for (std::size_t c = 0; c < d; ++c) r[c] += a * reg[c];
        }
        if (normalize) normalize_into(r.data(), D, r.data());
      }
      if (normalize) normalize_into(q, D, p.data());
      else std::copy(q, q + d, p.begin());
      float* o = out + i * d;
      for (std::size_t c = 0; c < d; ++c) o[c] = wp * p[c] + wr * r[c] + wc * cls_n[c];
      if (normalize) normalize_into(o, D, o);
    }
  }
}

void merge_pooled(std::size_t n, int D, const float* in, const std::uint32_t* pixels,
                  const std::int32_t* group, int m, float* out) {
  const std::size_t d = static_cast<std::size_t>(D);
  std::vector<double> acc(static_cast<std::size_t>(m) * d, 0.0), tot(static_cast<std::size_t>(m), 0.0);
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t g = static_cast<std::size_t>(group[i]);
    const double w = pixels[i];
    tot[g] += w;
    for (std::size_t c = 0; c < d; ++c) acc[g * d + c] += w * in[i * d + c];
  }
  for (std::size_t g = 0; g < static_cast<std::size_t>(m); ++g)
    for (std::size_t c = 0; c < d; ++c) out[g * d + c] = tot[g] > 0 ? static_cast<float>(acc[g * d + c] / tot[g]) : 0.0f;
}

}  // namespace frontier_seg

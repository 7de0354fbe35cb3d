#include "descriptors/pooling.hpp"

#include <algorithm>
#include <cassert>

namespace frontier_seg {

AxisWeights bilinear_axis(int pixels, int cells, int extent) {
  AxisWeights a;
  a.i0.resize(static_cast<std::size_t>(pixels));
  a.i1.resize(static_cast<std::size_t>(pixels));
  a.a1.resize(static_cast<std::size_t>(pixels));
  const double scale = static_cast<double>(cells) / extent;
  for (int x = 0; x < pixels; ++x) {
    double s = (x + 0.5) * scale - 0.5;
    if (s < 0) s = 0;
    int i0 = static_cast<int>(s);
    if (i0 > cells - 1) i0 = cells - 1;
    const int i1 = std::min(i0 + 1, cells - 1);
    float l = static_cast<float>(s - i0);
    if (i1 == i0) l = 0;
    a.i0[static_cast<std::size_t>(x)] = i0;
    a.i1[static_cast<std::size_t>(x)] = i1;
    a.a1[static_cast<std::size_t>(x)] = l;
  }
  return a;
}

SegmentWeights segment_grid_weights(int H, int W, const std::int32_t* labels, int n, int h, int w,
                                    int extent_w, int extent_h) {
  const AxisWeights ax = bilinear_axis(W, w, extent_w);
  const AxisWeights ay = bilinear_axis(H, h, extent_h);
  // Pass 1: each segment's bounding box in cell coordinates, so pass 2 can accumulate into small
  // dense boxes rather than an n x (h*w) matrix.
  std::vector<int> x0(static_cast<std::size_t>(n), w), x1(static_cast<std::size_t>(n), -1),
      y0(static_cast<std::size_t>(n), h), y1(static_cast<std::size_t>(n), -1);
  SegmentWeights sw;
  sw.n_segments = n;
  sw.n_cells = h * w;
  sw.pixels.assign(static_cast<std::size_t>(n), 0);
  for (int y = 0; y < H; ++y) {
    const std::int32_t* row = labels + static_cast<std::size_t>(y) * W;
    const int cy0 = ay.i0[static_cast<std::size_t>(y)], cy1 = ay.i1[static_cast<std::size_t>(y)];
    for (int x = 0; x < W; ++x) {
      const auto s = static_cast<std::size_t>(row[x]);
      assert(row[x] >= 0 && row[x] < n);
      sw.pixels[s]++;
      x0[s] = std::min(x0[s], ax.i0[static_cast<std::size_t>(x)]);
      x1[s] = std::max(x1[s], ax.i1[static_cast<std::size_t>(x)]);
      y0[s] = std::min(y0[s], cy0);
      y1[s] = std::max(y1[s], cy1);
    }
  }
  std::vector<std::size_t> box_off(static_cast<std::size_t>(n) + 1, 0);
  for (int s = 0; s < n; ++s) {
    const auto u = static_cast<std::size_t>(s);
    const std::size_t area = sw.pixels[u] ? static_cast<std::size_t>(x1[u] - x0[u] + 1) * (y1[u] - y0[u] + 1) : 0;
    box_off[u + 1] = box_off[u] + area;
  }
  std::vector<float> box(box_off[static_cast<std::size_t>(n)], 0.0f);
  for (int y = 0; y < H; ++y) {
    const std::int32_t* row = labels + static_cast<std::size_t>(y) * W;
    const auto yu = static_cast<std::size_t>(y);
    const int cy0 = ay.i0[yu], cy1 = ay.i1[yu];
    const float by = ay.a1[yu], ty = 1.0f - by;
    for (int x = 0; x < W; ++x) {
      const auto s = static_cast<std::size_t>(row[x]);
      const auto xu = static_cast<std::size_t>(x);
      const int bw = x1[s] - x0[s] + 1;
      float* b = box.data() + box_off[s];
      const int cx0 = ax.i0[xu] - x0[s], cx1 = ax.i1[xu] - x0[s];
      const float bx = ax.a1[xu], tx = 1.0f - bx;
      const int r0 = (cy0 - y0[s]) * bw, r1 = (cy1 - y0[s]) * bw;
      b[r0 + cx0] += ty * tx;
      b[r0 + cx1] += ty * bx;
      b[r1 + cx0] += by * tx;
      b[r1 + cx1] += by * bx;
    }
  }
  sw.row_ptr.assign(static_cast<std::size_t>(n) + 1, 0);
  for (int s = 0; s < n; ++s) {
    const auto u = static_cast<std::size_t>(s);
    const float inv = sw.pixels[u] ? 1.0f / static_cast<float>(sw.pixels[u]) : 0.0f;
    const int bw = x1[u] - x0[u] + 1;
    const float* b = box.data() + box_off[u];
    const std::size_t area = box_off[u + 1] - box_off[u];
    for (std::size_t i = 0; i < area; ++i) {
      if (b[i] == 0.0f) continue;
      const int gy = y0[u] + static_cast<int>(i) / bw, gx = x0[u] + static_cast<int>(i) % bw;
      sw.cell.push_back(gy * w + gx);
      sw.weight.push_back(b[i] * inv);
    }
    sw.row_ptr[u + 1] = static_cast<int>(sw.cell.size());
  }
  return sw;
}

void pool_features(const SegmentWeights& sw, int D, const float* features, float* out) {
  const std::size_t d = static_cast<std::size_t>(D);
#pragma omp parallel for schedule(dynamic, 8)
  for (int s = 0; s < sw.n_segments; ++s) {
    float* o = out + static_cast<std::size_t>(s) * d;
    std::fill(o, o + d, 0.0f);
    for (int j = sw.row_ptr[static_cast<std::size_t>(s)]; j < sw.row_ptr[static_cast<std::size_t>(s) + 1]; ++j) {
      const float wgt = sw.weight[static_cast<std::size_t>(j)];
      const float* f = features + static_cast<std::size_t>(sw.cell[static_cast<std::size_t>(j)]) * d;
      for (std::size_t c = 0; c < d; ++c) o[c] += wgt * f[c];
    }
  }
}

void pool_features_naive(int H, int W, const std::int32_t* labels, int n, int h, int w, int extent_w,
                         int extent_h, int D, const float* features, float* out) {
  const AxisWeights ax = bilinear_axis(W, w, extent_w);
  const AxisWeights ay = bilinear_axis(H, h, extent_h);
  const std::size_t d = static_cast<std::size_t>(D);
  std::vector<double> acc(static_cast<std::size_t>(n) * d, 0.0);
  std::vector<double> cnt(static_cast<std::size_t>(n), 0.0);
  std::vector<double> pix(d);
  for (int y = 0; y < H; ++y) {
    for (int x = 0; x < W; ++x) {
      const auto yu = static_cast<std::size_t>(y), xu = static_cast<std::size_t>(x);
      const float* f00 = features + (static_cast<std::size_t>(ay.i0[yu]) * w + ax.i0[xu]) * d;
      const float* f01 = features + (static_cast<std::size_t>(ay.i0[yu]) * w + ax.i1[xu]) * d;
      const float* f10 = features + (static_cast<std::size_t>(ay.i1[yu]) * w + ax.i0[xu]) * d;
      const float* f11 = features + (static_cast<std::size_t>(ay.i1[yu]) * w + ax.i1[xu]) * d;
      const double by = ay.a1[yu], bx = ax.a1[xu];
      const auto s = static_cast<std::size_t>(labels[yu * W + xu]);
      for (std::size_t c = 0; c < d; ++c) {
        pix[c] = (1 - by) * ((1 - bx) * f00[c] + bx * f01[c]) + by * ((1 - bx) * f10[c] + bx * f11[c]);
        acc[s * d + c] += pix[c];
      }
      cnt[s] += 1;
    }
  }
  for (std::size_t s = 0; s < static_cast<std::size_t>(n); ++s)
    for (std::size_t c = 0; c < d; ++c) out[s * d + c] = cnt[s] > 0 ? static_cast<float>(acc[s * d + c] / cnt[s]) : 0.0f;
}

}  // namespace frontier_seg

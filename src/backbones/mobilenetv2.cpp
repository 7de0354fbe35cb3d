#include "backbones/mobilenetv2.hpp"

#include <cblas.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <sstream>

#include "backbones/image_tensor.hpp"
#include "backbones/safetensors.hpp"
#include "descriptors/pooling.hpp"
#include "frontier_seg/error.hpp"

namespace frontier_seg {

namespace {

// Strides of features.1 .. features.17 in torchvision's inverted-residual setting.
const int kBlockStride[18] = {0, 1, 2, 1, 2, 1, 1, 2, 1, 1, 1, 1, 1, 1, 2, 1, 1, 1};
constexpr int kHyperLayers[3] = {6, 13, 17};

MobileNetV2::Conv load_conv_bn(WeightLoader& wl, const std::string& conv, const std::string& bn, int k,
                               bool depthwise, bool relu6) {
  std::vector<std::int64_t> ws = wl.shape_of(conv + ".weight");
  if (ws.size() != 4 || ws[2] != k || ws[3] != k || (depthwise && ws[1] != 1))
    throw Error(ErrorKind::Weights, wl.file().path(),
                "tensor '" + conv + ".weight' has shape " + shape_str(ws) + ", expected [C, " + (depthwise ? "1" : "Cin") +
                    ", " + std::to_string(k) + ", " + std::to_string(k) + "]");
  MobileNetV2::Conv c;
  c.cout = static_cast<int>(ws[0]);
  c.cin = depthwise ? c.cout : static_cast<int>(ws[1]);
  c.k = k;
  c.depthwise = depthwise;
  c.relu6 = relu6;
  c.w = wl.get(conv + ".weight", ws);
  const std::vector<std::int64_t> vs = {c.cout};
  const std::vector<float> gamma = wl.get(bn + ".weight", vs), beta = wl.get(bn + ".bias", vs),
                           mean = wl.get(bn + ".running_mean", vs), var = wl.get(bn + ".running_var", vs);
  if (wl.has(bn + ".num_batches_tracked")) wl.ignore(bn + ".num_batches_tracked");
  // Fold BatchNorm (eval mode, eps 1e-5 as torchvision) into the convolution.
  const std::size_t per = c.w.size() / static_cast<std::size_t>(c.cout);
  c.b.resize(static_cast<std::size_t>(c.cout));
  for (int o = 0; o < c.cout; ++o) {
    const auto u = static_cast<std::size_t>(o);
    const double s = gamma[u] / std::sqrt(static_cast<double>(var[u]) + 1e-5);
    for (std::size_t i = 0; i < per; ++i) c.w[u * per + i] = static_cast<float>(c.w[u * per + i] * s);
    c.b[u] = static_cast<float>(beta[u] - mean[u] * s);
  }
  return c;
}

struct Act {
  int c = 0, h = 0, w = 0;
  const float* d = nullptr;  // c x h x w, not owned
  std::size_t plane() const { return static_cast<std::size_t>(h) * w; }
};

int out_size(int n, int k, int stride) { return (n + 2 * (k / 2) - k) / stride + 1; }

// Grows a buffer without shrinking or re-zeroing it: the forward reuses its buffers across frames.
float* room(std::vector<float>& v, std::size_t n) {
  if (v.size() < n) v.resize(n);
  return v.data();
}

// Before an sgemm with beta = 1: each of c channels (channel stride cs) starts as its bias, plus
// the residual (same layout, channel stride rcs) when given. Saves OpenBLAS's zeroing pass and a
// bias pass over the output.
__attribute__((target_clones("avx2", "default"))) void fill_bias(float* p, std::size_t cs, int c, std::size_t n,
                                                                  const float* bias, const float* res, std::size_t rcs) {
  for (int ch = 0; ch < c; ++ch) {
    float* q = p + static_cast<std::size_t>(ch) * cs;
    const float b = bias[ch];
    if (res) {
      const float* r = res + static_cast<std::size_t>(ch) * rcs;
      for (std::size_t i = 0; i < n; ++i) q[i] = b + r[i];
    } else {
      for (std::size_t i = 0; i < n; ++i) q[i] = b;
    }
  }
}

__attribute__((target_clones("avx2", "default"))) void relu6_rows(float* p, std::size_t cs, int c, std::size_t n) {
  for (int ch = 0; ch < c; ++ch) {
    float* q = p + static_cast<std::size_t>(ch) * cs;
    for (std::size_t i = 0; i < n; ++i) q[i] = std::min(6.0f, std::max(0.0f, q[i]));
  }
}

// One output row of the 3x3 depthwise filter k (padding 1, stride s) over input rows r0 r1 r2 of
// width w (a zero row stands for padding), bias added and ReLU6 applied in the same pass. Plain
// loops the compiler vectorises; cloned for AVX2 because the library targets baseline x86-64.
__attribute__((target_clones("arch=skylake-avx512", "arch=haswell", "default"))) void dw_out_row(float* out, const float* r0, const float* r1,
                                                                   const float* r2, int w, int wo, int s, const float* k,
                                                                   float bias) {
  auto tap = [&](const float* r, int ix, const float* kr) {  // one kernel row at input column ix
    return (ix >= 1 ? kr[0] * r[ix - 1] : 0.0f) + (ix < w ? kr[1] * r[ix] : 0.0f) + (ix + 1 < w ? kr[2] * r[ix + 1] : 0.0f);
  };
  auto edge = [&](int x) {
    const int ix = x * s;
    const float v = bias + tap(r0, ix, k) + tap(r1, ix, k + 3) + tap(r2, ix, k + 6);
    out[x] = std::min(6.0f, std::max(0.0f, v));
  };
  edge(0);
  int x = 1;
  const float a0 = k[0], a1 = k[1], a2 = k[2], b0 = k[3], b1 = k[4], b2 = k[5], c0 = k[6], c1 = k[7], c2 = k[8];
  if (s == 1) {
    for (; x + 1 < w; ++x) {
      const float v = bias + (a0 * r0[x - 1] + a1 * r0[x] + a2 * r0[x + 1]) + (b0 * r1[x - 1] + b1 * r1[x] + b2 * r1[x + 1]) +
                      (c0 * r2[x - 1] + c1 * r2[x] + c2 * r2[x + 1]);
      out[x] = std::min(6.0f, std::max(0.0f, v));
    }
  } else {
    for (; 2 * x + 1 < w; ++x) {
      const int i = 2 * x;
      const float v = bias + (a0 * r0[i - 1] + a1 * r0[i] + a2 * r0[i + 1]) + (b0 * r1[i - 1] + b1 * r1[i] + b2 * r1[i + 1]) +
                      (c0 * r2[i - 1] + c1 * r2[i] + c2 * r2[i + 1]);
      out[x] = std::min(6.0f, std::max(0.0f, v));
    }
  }
  for (; x < wo; ++x) edge(x);
}

}  // namespace

// Runs one block over a band of output rows per thread, in strips small enough that the
// expanded (6x wider) activations of a strip stay in L2: expand 1x1 -> ReLU6 -> depthwise 3x3 ->
// ReLU6 -> project 1x1 (+ residual) per strip instead of a full-resolution pass per layer.
// Consecutive strips of a band share their overlapping expanded rows, so only the band edges
// compute a halo row twice. Every output value is computed by the same arithmetic whatever the
// band split, so the result does not depend on the thread count.
void MobileNetV2::run_block(const Block& b, const float* in, int cin, int h, int w, float* out) {
  const Conv *ex = nullptr, *dw = nullptr, *pr = nullptr, *dense = nullptr;
  if (b.convs.size() == 3) {
    ex = &b.convs[0];
    dw = &b.convs[1];
    pr = &b.convs[2];
  } else if (b.convs.size() == 2) {
    dw = &b.convs[0];
    pr = &b.convs[1];
  } else if (b.convs[0].k == 1) {
    pr = &b.convs[0];
  } else {
    dense = &b.convs[0];
  }
  const int s = b.stride;
  const int ho = out_size(h, 3, s), wo = out_size(w, 3, s);
  const int cmid = dw ? dw->cout : cin;  // channels entering the depthwise filter
  const int cout = b.convs.back().cout;
  const std::size_t plane_in = static_cast<std::size_t>(h) * w, plane_out = static_cast<std::size_t>(ho) * wo;
  // Strip height: the expanded rows of one strip within ~1 MB.
  const std::size_t budget = 256 * 1024;
  const std::size_t per_row = static_cast<std::size_t>(std::max(cmid, cout)) * static_cast<std::size_t>(std::max(w, wo)) * s;
  const int sr = static_cast<int>(std::max<std::size_t>(1, std::min<std::size_t>(ho, budget / std::max<std::size_t>(1, per_row))));
  const int cap = sr * s + 2;  // input rows one strip can need
  const float* residual = b.residual ? in : nullptr;
  if (scratch_.size() < static_cast<std::size_t>(omp_get_max_threads())) scratch_.resize(static_cast<std::size_t>(omp_get_max_threads()));

#pragma omp parallel
  {
    const int nt = omp_get_num_threads(), t = omp_get_thread_num();
    Scratch& sc = scratch_[static_cast<std::size_t>(t)];
    const int y_begin = static_cast<int>(static_cast<long>(ho) * t / nt), y_end = static_cast<int>(static_cast<long>(ho) * (t + 1) / nt);
    int e0 = 0, e1 = 0;  // expanded input rows held
    const std::size_t ecs = static_cast<std::size_t>(cap) * w;  // channel stride of the expanded buffer
    float* E = ex ? room(sc.expanded, static_cast<std::size_t>(cmid) * ecs) : nullptr;
    for (int oy0 = y_begin; oy0 < y_end; oy0 += sr) {
      const int oy1 = std::min(y_end, oy0 + sr), n_out = (oy1 - oy0) * wo;
      float* dst = out + static_cast<std::size_t>(oy0) * wo;
      if (dense) {  // stem: im2col of the strip, one sgemm
        const int kk = 9;  // the 3x3 stem (its shape is checked at load)
        float* col = room(sc.col, static_cast<std::size_t>(cin) * kk * n_out);
        for (int ci = 0; ci < cin; ++ci)
          for (int ky = 0; ky < 3; ++ky)
            for (int kx = 0; kx < 3; ++kx) {
              float* cp = col + (static_cast<std::size_t>(ci) * kk + ky * 3 + kx) * n_out;
              const float* src = in + static_cast<std::size_t>(ci) * plane_in;
              for (int y = oy0; y < oy1; ++y) {
                const int iy = y * s - 1 + ky;
                float* row = cp + static_cast<std::size_t>(y - oy0) * wo;
                for (int x = 0; x < wo; ++x) {
                  const int ix = x * s - 1 + kx;
                  row[x] = (iy >= 0 && iy < h && ix >= 0 && ix < w) ? src[static_cast<std::size_t>(iy) * w + ix] : 0.0f;
                }
              }
            }
        fill_bias(dst, plane_out, cout, static_cast<std::size_t>(n_out), dense->b.data(), nullptr, 0);
        cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, cout, n_out, cin * kk, 1.0f, dense->w.data(), cin * kk, col,
                    n_out, 1.0f, dst, static_cast<int>(plane_out));
        if (dense->relu6) relu6_rows(dst, plane_out, cout, static_cast<std::size_t>(n_out));
        continue;
      }
      const float* pin = in + static_cast<std::size_t>(oy0) * w;  // project's input: block input rows
      int pin_ld = static_cast<int>(plane_in);
      if (dw) {
        const int r0 = std::max(0, oy0 * s - 1), r1 = std::min(h, (oy1 - 1) * s + 2);
        const float* msrc = in;  // depthwise input: row r of channel c at msrc + c*mcs + (r - m0)*w
        std::size_t mcs = plane_in;
        int m0 = 0;
        if (ex) {
          if (r0 < e1 && r0 >= e0) {  // keep the overlap, slide it to the front
            if (r0 > e0)
              for (int c = 0; c < cmid; ++c) {
                float* p = E + static_cast<std::size_t>(c) * ecs;
                std::memmove(p, p + static_cast<std::size_t>(r0 - e0) * w, static_cast<std::size_t>(e1 - r0) * w * sizeof(float));
              }
          } else {
            e1 = r0;
          }
          e0 = r0;
          if (r1 > e1) {
            float* dstE = E + static_cast<std::size_t>(e1 - e0) * w;
            const int n_new = (r1 - e1) * w;
            fill_bias(dstE, ecs, cmid, static_cast<std::size_t>(n_new), ex->b.data(), nullptr, 0);
            cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, cmid, n_new, cin, 1.0f, ex->w.data(), cin,
                        in + static_cast<std::size_t>(e1) * w, static_cast<int>(plane_in), 1.0f, dstE, static_cast<int>(ecs));
            relu6_rows(dstE, ecs, cmid, static_cast<std::size_t>(n_new));
            e1 = r1;
          }
          msrc = E;
          mcs = ecs;
          m0 = e0;
        }
        float* D = room(sc.dw, static_cast<std::size_t>(cmid) * n_out);
        if (sc.zero.size() < static_cast<std::size_t>(w)) sc.zero.assign(static_cast<std::size_t>(w), 0.0f);
        const float* zero = sc.zero.data();
        for (int c = 0; c < cmid; ++c) {
          const float* k = dw->w.data() + static_cast<std::size_t>(c) * 9;
          const float* src = msrc + static_cast<std::size_t>(c) * mcs;
          for (int oy = oy0; oy < oy1; ++oy) {
            const float* rows[3];
            for (int ky = 0; ky < 3; ++ky) {
              const int iy = oy * s - 1 + ky;
              rows[ky] = iy < 0 || iy >= h ? zero : src + static_cast<std::size_t>(iy - m0) * w;
            }
            dw_out_row(D + static_cast<std::size_t>(c) * n_out + static_cast<std::size_t>(oy - oy0) * wo, rows[0], rows[1],
                       rows[2], w, wo, s, k, dw->b[static_cast<std::size_t>(c)]);
          }
        }
        pin = D;
        pin_ld = n_out;
      }
      fill_bias(dst, plane_out, cout, static_cast<std::size_t>(n_out), pr->b.data(),
                residual ? residual + static_cast<std::size_t>(oy0) * w : nullptr, plane_in);
      cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, cout, n_out, pr->cin, 1.0f, pr->w.data(), pr->cin, pin, pin_ld, 1.0f,
                  dst, static_cast<int>(plane_out));
      if (pr->relu6) relu6_rows(dst, plane_out, cout, static_cast<std::size_t>(n_out));
    }
  }
}

namespace {

// o[c] = (1-by)((1-bx) p00[c] + bx p01[c]) + by((1-bx) p10[c] + bx p11[c]) over contiguous channels.
__attribute__((target_clones("avx2", "default"))) void blend4(int n, const float* p00, const float* p01, const float* p10,
                                                               const float* p11, float bx, float by, float* o) {
  for (int c = 0; c < n; ++c) o[c] = (1 - by) * ((1 - bx) * p00[c] + bx * p01[c]) + by * ((1 - bx) * p10[c] + bx * p11[c]);
}

// Bilinear (align_corners=False) resample of a CHW map to h x w, written cell-major (HWC) into
// out at channel offset `off` of `stride` channels, L2-normalised per cell when `normalize`. The
// (small) input is first transposed to HWC so every tap reads contiguous channels.
void to_grid(const Act& a, int h, int w, bool normalize, std::size_t off, std::size_t stride, float* out) {
  const AxisWeights ax = bilinear_axis(w, a.w, w), ay = bilinear_axis(h, a.h, h);
  const std::size_t plane = a.plane(), C = static_cast<std::size_t>(a.c);
  std::vector<float> hwc(plane * C);
  for (std::size_t c = 0; c < C; ++c)
    for (std::size_t i = 0; i < plane; ++i) hwc[i * C + c] = a.d[c * plane + i];
#pragma omp parallel for schedule(static)
  for (int y = 0; y < h; ++y) {
    const auto yu = static_cast<std::size_t>(y);
    for (int x = 0; x < w; ++x) {
      const auto xu = static_cast<std::size_t>(x);
      float* o = out + (yu * static_cast<std::size_t>(w) + xu) * stride + off;
      const std::size_t r0 = static_cast<std::size_t>(ay.i0[yu]) * a.w, r1 = static_cast<std::size_t>(ay.i1[yu]) * a.w;
      const std::size_t c0 = static_cast<std::size_t>(ax.i0[xu]), c1 = static_cast<std::size_t>(ax.i1[xu]);
      blend4(a.c, hwc.data() + (r0 + c0) * C, hwc.data() + (r0 + c1) * C, hwc.data() + (r1 + c0) * C, hwc.data() + (r1 + c1) * C,
             ax.a1[xu], ay.a1[yu], o);
      if (!normalize) continue;
      double n2 = 0;
      for (std::size_t c = 0; c < C; ++c) n2 += static_cast<double>(o[c]) * o[c];
      if (n2 > 0) {
        const float inv = static_cast<float>(1.0 / std::sqrt(n2));
        for (std::size_t c = 0; c < C; ++c) o[c] *= inv;
      }
    }
  }
}

void parse_triplet(const std::map<std::string, std::string>& md, const char* key, float out[3]) {
  auto it = md.find(key);
  if (it == md.end()) return;
  std::stringstream ss(it->second);
  std::string tok;
  float v[3];
  int n = 0;
  while (std::getline(ss, tok, ',') && n < 4) {
    try {
      v[n < 3 ? n : 2] = std::stof(tok);
    } catch (const std::exception&) {
      return;
    }
    ++n;
  }
  if (n == 3 && v[0] != 0 && v[1] != 0 && v[2] != 0) std::copy(v, v + 3, out);
}

}  // namespace

MobileNetV2::MobileNetV2(const std::string& weights_path, int layer) : path_(weights_path), layer_(layer) {
  if (layer < -1 || layer > 18) throw Error(ErrorKind::InvalidArgument, "", "mobilenetv2 --layer must be -1 or 0..18");
  const float imnet_mean[3] = {0.485f, 0.456f, 0.406f}, imnet_std[3] = {0.229f, 0.224f, 0.225f};
  std::copy(imnet_mean, imnet_mean + 3, mean_);
  std::copy(imnet_std, imnet_std + 3, std_);
  SafeTensors st(weights_path);
  if (!st.has("features.0.0.weight") && !st.has("features.18.0.weight"))
    throw Error(ErrorKind::Weights, weights_path, "not a torchvision mobilenet_v2 checkpoint (no features.0.0.weight)");
  parse_triplet(st.metadata(), "mean", mean_);
  parse_triplet(st.metadata(), "std", std_);
  WeightLoader wl(st, "");
  Block stem;
  stem.stride = 2;
  stem.convs.push_back(load_conv_bn(wl, "features.0.0", "features.0.1", 3, false, true));
  blocks_.push_back(std::move(stem));
  int cin = blocks_[0].convs[0].cout;
  for (int i = 1; i <= 17; ++i) {
    const std::string p = "features." + std::to_string(i) + ".conv.";
    Block b;
    b.stride = kBlockStride[i];
    const bool expand = wl.has(p + "3.weight");
    if (expand) {
      b.convs.push_back(load_conv_bn(wl, p + "0.0", p + "0.1", 1, false, true));
      b.convs.push_back(load_conv_bn(wl, p + "1.0", p + "1.1", 3, true, true));
      b.convs.push_back(load_conv_bn(wl, p + "2", p + "3", 1, false, false));
    } else {
      b.convs.push_back(load_conv_bn(wl, p + "0.0", p + "0.1", 3, true, true));
      b.convs.push_back(load_conv_bn(wl, p + "1", p + "2", 1, false, false));
    }
    for (std::size_t j = 0; j < b.convs.size(); ++j) {
      const int want = j == 0 ? cin : b.convs[j - 1].cout;
      if (b.convs[j].cin != want)
        throw Error(ErrorKind::Weights, weights_path, "features." + std::to_string(i) + " expects " + std::to_string(want) +
                                                          " input channels, its weights have " + std::to_string(b.convs[j].cin));
    }
    const int cout = b.convs.back().cout;
    b.residual = kBlockStride[i] == 1 && cin == cout;
    cin = cout;
    blocks_.push_back(std::move(b));
  }
  Block head;
  head.convs.push_back(load_conv_bn(wl, "features.18.0", "features.18.1", 1, false, true));
  if (head.convs[0].cin != cin)
    throw Error(ErrorKind::Weights, weights_path, "features.18 expects " + std::to_string(cin) + " input channels");
  blocks_.push_back(std::move(head));
  for (const char* extra : {"classifier.1.weight", "classifier.1.bias"})
    if (wl.has(extra)) wl.ignore(extra);
  wl.check_all_used("mobilenet_v2");
  if (layer_ < 0) {
    dim_ = 0;
    for (int l : kHyperLayers) dim_ += blocks_[static_cast<std::size_t>(l)].convs.back().cout;
  } else {
    dim_ = blocks_[static_cast<std::size_t>(layer_)].convs.back().cout;
  }
}

std::string MobileNetV2::describe() const {
  std::string s = "mobilenetv2 (" + path_ + "): ";
  s += layer_ < 0 ? "hypercolumn of features.6/13/17, each L2-normalised, stride 8" : "features." + std::to_string(layer_);
  return s + ", D=" + std::to_string(dim_);
}

FeatureMap MobileNetV2::extract(const ImageView& rgb) {
  if (rgb.width < min_input_size() || rgb.height < min_input_size())
    throw Error(ErrorKind::InvalidArgument, "", "mobilenetv2 needs images of at least 32x32 pixels");
  const std::vector<float> image = image_to_chw(rgb, mean_, std_);
  const int last = layer_ < 0 ? kHyperLayers[2] : layer_;
  // Block outputs ping-pong between two buffers; the hypercolumn's layers get their own.
  Act x{3, rgb.height, rgb.width, image.data()};
  std::vector<Act> keep;
  for (int i = 0; i <= last; ++i) {
    const Block& b = blocks_[static_cast<std::size_t>(i)];
    Act y;
    y.c = b.convs.back().cout;
    y.h = out_size(x.h, 3, b.stride);
    y.w = out_size(x.w, 3, b.stride);
    int slot = -1;
    for (int j = 0; j < 3; ++j)
      if (layer_ < 0 && i == kHyperLayers[j]) slot = j;
    std::vector<float>& buf = slot >= 0 ? keep_[static_cast<std::size_t>(slot)] : act_[static_cast<std::size_t>(i % 2)];
    float* o = room(buf, static_cast<std::size_t>(y.c) * y.plane());
    run_block(b, x.d, x.c, x.h, x.w, o);
    y.d = o;
    if (slot >= 0) keep.push_back(y);
    x = y;
  }
  FeatureMap fm;
  fm.dim = dim_;
  const Act& grid = layer_ < 0 ? keep[0] : x;
  fm.h = grid.h;
  fm.w = grid.w;
  // Padded convolutions keep the whole image in view: the grid spans it.
  fm.extent_w = rgb.width;
  fm.extent_h = rgb.height;
  fm.data.assign(static_cast<std::size_t>(fm.h) * fm.w * fm.dim, 0.0f);
  if (layer_ < 0) {
    std::size_t off = 0;
    for (const Act& a : keep) {
      to_grid(a, fm.h, fm.w, true, off, static_cast<std::size_t>(fm.dim), fm.data.data());
      off += static_cast<std::size_t>(a.c);
    }
  } else {
    to_grid(x, fm.h, fm.w, false, 0, static_cast<std::size_t>(fm.dim), fm.data.data());
  }
  // Global token: the average of the dense map, so it lives in the same space as the descriptors.
  fm.cls.assign(static_cast<std::size_t>(fm.dim), 0.0f);
  const std::size_t cells = static_cast<std::size_t>(fm.h) * fm.w;
  std::vector<double> acc(static_cast<std::size_t>(fm.dim), 0.0);
  for (std::size_t i = 0; i < cells; ++i)
    for (std::size_t c = 0; c < static_cast<std::size_t>(fm.dim); ++c) acc[c] += fm.data[i * fm.dim + c];
  for (std::size_t c = 0; c < acc.size(); ++c) fm.cls[c] = static_cast<float>(acc[c] / static_cast<double>(cells));
  return fm;
}

std::unique_ptr<Backbone> make_mobilenetv2(const BackboneOptions& o) {
  const std::string path = resolve_weights_path(
      o.weights, "mobilenetv2",
      "pass a torchvision mobilenet_v2 state_dict saved as safetensors (see README: two lines of Python)");
  return std::make_unique<MobileNetV2>(path, o.layer);
}

}  // namespace frontier_seg

#include "backbones/mobilenetv2.hpp"

#include <cblas.h>

#include <algorithm>
#include <cmath>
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

MobileNetV2::Conv load_conv_bn(WeightLoader& wl, const std::string& conv, const std::string& bn, int k, int stride,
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
  c.stride = stride;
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
  std::vector<float> d;  // c x h x w
};

int out_size(int n, int k, int stride) { return (n + 2 * (k / 2) - k) / stride + 1; }

void finish_act(const MobileNetV2::Conv& cv, Act& o) {
  const std::size_t plane = static_cast<std::size_t>(o.h) * o.w;
#pragma omp parallel for schedule(static)
  for (int ch = 0; ch < o.c; ++ch) {
    float* p = o.d.data() + static_cast<std::size_t>(ch) * plane;
    const float b = cv.b[static_cast<std::size_t>(ch)];
    if (cv.relu6)
      for (std::size_t i = 0; i < plane; ++i) p[i] = std::min(6.0f, std::max(0.0f, p[i] + b));
    else
      for (std::size_t i = 0; i < plane; ++i) p[i] += b;
  }
}

// Dense k x k convolution with symmetric padding k/2 via im2col + sgemm (the stem and 1x1 convs).
Act conv_dense(const MobileNetV2::Conv& cv, const Act& in) {
  Act o;
  o.c = cv.cout;
  o.h = out_size(in.h, cv.k, cv.stride);
  o.w = out_size(in.w, cv.k, cv.stride);
  const std::size_t plane = static_cast<std::size_t>(o.h) * o.w;
  o.d.resize(static_cast<std::size_t>(o.c) * plane);
  if (cv.k == 1 && cv.stride == 1) {
    cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, o.c, static_cast<int>(plane), in.c, 1.0f, cv.w.data(), in.c,
                in.d.data(), static_cast<int>(plane), 0.0f, o.d.data(), static_cast<int>(plane));
  } else {
    const int kk = cv.k * cv.k, pad = cv.k / 2;
    std::vector<float> col(static_cast<std::size_t>(in.c) * kk * plane);
#pragma omp parallel for schedule(static)
    for (int ci = 0; ci < in.c; ++ci)
      for (int ky = 0; ky < cv.k; ++ky)
        for (int kx = 0; kx < cv.k; ++kx) {
          float* dst = col.data() + (static_cast<std::size_t>(ci) * kk + static_cast<std::size_t>(ky * cv.k + kx)) * plane;
          const float* src = in.d.data() + static_cast<std::size_t>(ci) * in.h * in.w;
          for (int y = 0; y < o.h; ++y) {
            const int iy = y * cv.stride - pad + ky;
            for (int x = 0; x < o.w; ++x) {
              const int ix = x * cv.stride - pad + kx;
              dst[static_cast<std::size_t>(y) * o.w + x] =
                  (iy >= 0 && iy < in.h && ix >= 0 && ix < in.w) ? src[static_cast<std::size_t>(iy) * in.w + ix] : 0.0f;
            }
          }
        }
    cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, o.c, static_cast<int>(plane), in.c * kk, 1.0f, cv.w.data(),
                in.c * kk, col.data(), static_cast<int>(plane), 0.0f, o.d.data(), static_cast<int>(plane));
  }
  finish_act(cv, o);
  return o;
}

// Depthwise 3x3, padding 1. Interior pixels take a branch-free path.
Act conv_depthwise(const MobileNetV2::Conv& cv, const Act& in) {
  Act o;
  o.c = cv.cout;
  o.h = out_size(in.h, 3, cv.stride);
  o.w = out_size(in.w, 3, cv.stride);
  o.d.resize(static_cast<std::size_t>(o.c) * o.h * o.w);
  const int s = cv.stride;
#pragma omp parallel for schedule(static)
  for (int ch = 0; ch < o.c; ++ch) {
    const float* src = in.d.data() + static_cast<std::size_t>(ch) * in.h * in.w;
    const float* k = cv.w.data() + static_cast<std::size_t>(ch) * 9;
    float* dst = o.d.data() + static_cast<std::size_t>(ch) * o.h * o.w;
    for (int y = 0; y < o.h; ++y) {
      const int iy = y * s - 1;
      for (int x = 0; x < o.w; ++x) {
        const int ix = x * s - 1;
        float acc = 0;
        if (iy >= 0 && iy + 2 < in.h && ix >= 0 && ix + 2 < in.w) {
          const float* r0 = src + static_cast<std::size_t>(iy) * in.w + ix;
          const float* r1 = r0 + in.w;
          const float* r2 = r1 + in.w;
          acc = k[0] * r0[0] + k[1] * r0[1] + k[2] * r0[2] + k[3] * r1[0] + k[4] * r1[1] + k[5] * r1[2] + k[6] * r2[0] +
                k[7] * r2[1] + k[8] * r2[2];
        } else {
          for (int ky = 0; ky < 3; ++ky) {
            const int yy = iy + ky;
            if (yy < 0 || yy >= in.h) continue;
            for (int kx = 0; kx < 3; ++kx) {
              const int xx = ix + kx;
              if (xx < 0 || xx >= in.w) continue;
              acc += k[ky * 3 + kx] * src[static_cast<std::size_t>(yy) * in.w + xx];
            }
          }
        }
        dst[static_cast<std::size_t>(y) * o.w + x] = acc;
      }
    }
  }
  finish_act(cv, o);
  return o;
}

Act run_block(const MobileNetV2::Block& b, const Act& in) {
  Act x = in;
  for (const auto& cv : b.convs) x = cv.depthwise ? conv_depthwise(cv, x) : conv_dense(cv, x);
  if (b.residual)
    for (std::size_t i = 0; i < x.d.size(); ++i) x.d[i] += in.d[i];
  return x;
}

// Bilinear (align_corners=False) resample of a CHW map to h x w, written cell-major (HWC) into
// out at channel offset `off` of `stride` channels, L2-normalised per cell when `normalize`.
void to_grid(const Act& a, int h, int w, bool normalize, std::size_t off, std::size_t stride, float* out) {
  const AxisWeights ax = bilinear_axis(w, a.w, w), ay = bilinear_axis(h, a.h, h);
  const std::size_t plane = static_cast<std::size_t>(a.h) * a.w;
#pragma omp parallel for schedule(static)
  for (int y = 0; y < h; ++y) {
    const auto yu = static_cast<std::size_t>(y);
    for (int x = 0; x < w; ++x) {
      const auto xu = static_cast<std::size_t>(x);
      float* o = out + (yu * static_cast<std::size_t>(w) + xu) * stride + off;
      const std::size_t i00 = static_cast<std::size_t>(ay.i0[yu]) * a.w + ax.i0[xu], i01 = static_cast<std::size_t>(ay.i0[yu]) * a.w + ax.i1[xu],
                        i10 = static_cast<std::size_t>(ay.i1[yu]) * a.w + ax.i0[xu], i11 = static_cast<std::size_t>(ay.i1[yu]) * a.w + ax.i1[xu];
      const float by = ay.a1[yu], bx = ax.a1[xu];
      double n2 = 0;
      for (int c = 0; c < a.c; ++c) {
        const float* p = a.d.data() + static_cast<std::size_t>(c) * plane;
        const float v = (1 - by) * ((1 - bx) * p[i00] + bx * p[i01]) + by * ((1 - bx) * p[i10] + bx * p[i11]);
        o[c] = v;
        n2 += static_cast<double>(v) * v;
      }
      if (normalize && n2 > 0) {
        const float inv = static_cast<float>(1.0 / std::sqrt(n2));
        for (int c = 0; c < a.c; ++c) o[c] *= inv;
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
  stem.convs.push_back(load_conv_bn(wl, "features.0.0", "features.0.1", 3, 2, false, true));
  blocks_.push_back(std::move(stem));
  int cin = blocks_[0].convs[0].cout;
  for (int i = 1; i <= 17; ++i) {
    const std::string p = "features." + std::to_string(i) + ".conv.";
    Block b;
    const bool expand = wl.has(p + "3.weight");
    if (expand) {
      b.convs.push_back(load_conv_bn(wl, p + "0.0", p + "0.1", 1, 1, false, true));
      b.convs.push_back(load_conv_bn(wl, p + "1.0", p + "1.1", 3, kBlockStride[i], true, true));
      b.convs.push_back(load_conv_bn(wl, p + "2", p + "3", 1, 1, false, false));
    } else {
      b.convs.push_back(load_conv_bn(wl, p + "0.0", p + "0.1", 3, kBlockStride[i], true, true));
      b.convs.push_back(load_conv_bn(wl, p + "1", p + "2", 1, 1, false, false));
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
  head.convs.push_back(load_conv_bn(wl, "features.18.0", "features.18.1", 1, 1, false, true));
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
  Act x;
  x.c = 3;
  x.h = rgb.height;
  x.w = rgb.width;
  x.d = image_to_chw(rgb, mean_, std_);
  const int last = layer_ < 0 ? kHyperLayers[2] : layer_;
  std::vector<Act> keep;
  Act out_layer;
  for (int i = 0; i <= last; ++i) {
    x = run_block(blocks_[static_cast<std::size_t>(i)], x);
    if (layer_ < 0 && (i == kHyperLayers[0] || i == kHyperLayers[1] || i == kHyperLayers[2])) keep.push_back(x);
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

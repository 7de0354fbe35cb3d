#include "backbones/dinov2.hpp"

#include <cblas.h>

#include <algorithm>
#include <cmath>

#include "backbones/attention.hpp"
#include "backbones/image_tensor.hpp"
#include "backbones/safetensors.hpp"
#include "backbones/vec_math.hpp"
#include "common/threads.hpp"
#include "frontier_seg/error.hpp"

namespace frontier_seg {

namespace {

constexpr float kLnEps = 1e-6f;
const float kMean[3] = {0.485f, 0.456f, 0.406f};
const float kStd[3] = {0.229f, 0.224f, 0.225f};

double keys_cubic(double x) {
  const double a = -0.5;
  x = std::fabs(x);
  if (x < 1) return ((a + 2) * x - (a + 3)) * x * x + 1;
  if (x < 2) return (((x - 5) * x + 8) * x - 4) * a;
  return 0;
}

struct Taps {
  std::vector<int> start, count;
  std::vector<std::vector<double>> w;
};

// Tap positions and weights of one axis, as PyTorch's antialiased interpolation computes them.
Taps aa_taps(int in, int out) {
  Taps t;
  const double scale = static_cast<double>(in) / out;
  const double support = scale >= 1.0 ? 2.0 * scale : 2.0;
  const double invscale = scale >= 1.0 ? 1.0 / scale : 1.0;
  for (int i = 0; i < out; ++i) {
    const double center = scale * (i + 0.5);
    const int xmin = std::max(static_cast<int>(center - support + 0.5), 0);
    const int xmax = std::min(static_cast<int>(center + support + 0.5), in);
    std::vector<double> w;
    double total = 0;
    for (int j = 0; j < xmax - xmin; ++j) {
      const double v = keys_cubic((j + xmin - center + 0.5) * invscale);
      w.push_back(v);
      total += v;
    }
    if (total != 0)
      for (double& v : w) v /= total;
    t.start.push_back(xmin);
    t.count.push_back(xmax - xmin);
    t.w.push_back(std::move(w));
  }
  return t;
}

void layer_norm(std::size_t n, int D, const float* x, const float* g, const float* b, float* y) {
#pragma omp parallel for schedule(static)
  for (long long i = 0; i < static_cast<long long>(n); ++i)
    layer_norm_row(x + static_cast<std::size_t>(i) * D, D, g, b, kLnEps, y + static_cast<std::size_t>(i) * D);
}

// y (n x out) = x (n x in) * W^T + b, W row-major out x in (PyTorch Linear layout).
void linear(std::size_t n, int in, int out, const float* x, const float* W, const float* b, float* y) {
  for (std::size_t i = 0; i < n; ++i) std::copy(b, b + out, y + i * static_cast<std::size_t>(out));
  cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, static_cast<int>(n), out, in, 1.0f, x, in, W, in, 1.0f, y, out);
}

// The LayerScale residual x[t, c] += scale[c] * y[t, c] over n rows of D, then, when g is given,
// out = LayerNorm(x) (g, b; out may be x) while the row is still in L1.
void residual_norm(std::size_t n, int D, const float* scale, const float* y, float* x, const float* g, const float* b, float* out) {
#pragma omp parallel for schedule(static)
  for (long long t = 0; t < static_cast<long long>(n); ++t) {
    float* xr = x + static_cast<std::size_t>(t) * D;
    const float* yr = y + static_cast<std::size_t>(t) * D;
    for (int c = 0; c < D; ++c) xr[c] += scale[c] * yr[c];
    if (g) layer_norm_row(xr, D, g, b, kLnEps, out + static_cast<std::size_t>(t) * D);
  }
}

}  // namespace

std::vector<float> resize_bicubic_aa(const float* in, int in_h, int in_w, int dim, int out_h, int out_w) {
  const Taps tx = aa_taps(in_w, out_w), ty = aa_taps(in_h, out_h);
  const std::size_t d = static_cast<std::size_t>(dim);
  // Width first, then height (PyTorch's order of the separable passes).
  std::vector<double> tmp(static_cast<std::size_t>(in_h) * out_w * d, 0.0);
  for (int y = 0; y < in_h; ++y)
    for (int x = 0; x < out_w; ++x) {
      double* o = tmp.data() + (static_cast<std::size_t>(y) * out_w + x) * d;
      for (int j = 0; j < tx.count[static_cast<std::size_t>(x)]; ++j) {
        const double w = tx.w[static_cast<std::size_t>(x)][static_cast<std::size_t>(j)];
        const float* src = in + (static_cast<std::size_t>(y) * in_w + tx.start[static_cast<std::size_t>(x)] + j) * d;
        for (std::size_t c = 0; c < d; ++c) o[c] += w * src[c];
      }
    }
  std::vector<float> out(static_cast<std::size_t>(out_h) * out_w * d, 0.0f);
  for (int y = 0; y < out_h; ++y)
    for (int x = 0; x < out_w; ++x) {
      float* o = out.data() + (static_cast<std::size_t>(y) * out_w + x) * d;
      std::vector<double> acc(d, 0.0);
      for (int j = 0; j < ty.count[static_cast<std::size_t>(y)]; ++j) {
        const double w = ty.w[static_cast<std::size_t>(y)][static_cast<std::size_t>(j)];
        const double* src = tmp.data() + (static_cast<std::size_t>(ty.start[static_cast<std::size_t>(y)] + j) * out_w + x) * d;
        for (std::size_t c = 0; c < d; ++c) acc[c] += w * src[c];
      }
      for (std::size_t c = 0; c < d; ++c) o[c] = static_cast<float>(acc[c]);
    }
  return out;
}

DinoV2::DinoV2(const std::string& weights_path, int layer) : path_(weights_path), layer_(layer) {
  SafeTensors st(weights_path);
  WeightLoader wl(st, "dinov2.");
  if (!wl.has("embeddings.cls_token") || !wl.has("embeddings.patch_embeddings.projection.weight"))
    throw Error(ErrorKind::Weights, weights_path,
                "not a Hugging Face DINOv2 checkpoint (no embeddings.cls_token / embeddings.patch_embeddings.projection.weight)");
  const std::vector<std::int64_t> cs = wl.shape_of("embeddings.cls_token");
  if (cs.size() != 3 || cs[0] != 1 || cs[1] != 1 || cs[2] <= 0 || cs[2] % 64 != 0)
    throw Error(ErrorKind::Weights, weights_path, "embeddings.cls_token has shape " + shape_str(cs) + ", expected [1, 1, D] with D a multiple of 64");
  D_ = static_cast<int>(cs[2]);
  heads_ = D_ / 64;
  const std::int64_t D = D_;
  cls_ = wl.get("embeddings.cls_token", {1, 1, D});
  if (wl.has("embeddings.register_tokens")) {
    const auto rs = wl.shape_of("embeddings.register_tokens");
    if (rs.size() != 3 || rs[0] != 1 || rs[2] != D)
      throw Error(ErrorKind::Weights, weights_path, "embeddings.register_tokens has shape " + shape_str(rs) + ", expected [1, R, " + std::to_string(D) + "]");
    R_ = static_cast<int>(rs[1]);
    reg_ = wl.get("embeddings.register_tokens", rs);
  }
  if (wl.has("embeddings.mask_token")) wl.ignore("embeddings.mask_token");  // used only for masked pre-training
  const auto ps = wl.shape_of("embeddings.position_embeddings");
  if (ps.size() != 3 || ps[0] != 1 || ps[2] != D || ps[1] < 2)
    throw Error(ErrorKind::Weights, weights_path, "embeddings.position_embeddings has shape " + shape_str(ps) + ", expected [1, 1 + N, " + std::to_string(D) + "]");
  const std::int64_t npos = ps[1] - 1;
  pos_grid_ = static_cast<int>(std::lround(std::sqrt(static_cast<double>(npos))));
  if (static_cast<std::int64_t>(pos_grid_) * pos_grid_ != npos)
    throw Error(ErrorKind::Weights, weights_path, "position embeddings for " + std::to_string(npos) + " patches are not a square grid");
  pos_ = wl.get("embeddings.position_embeddings", ps);
  patch_w_ = wl.get("embeddings.patch_embeddings.projection.weight", {D, 3, kPatch, kPatch});
  patch_b_ = wl.get("embeddings.patch_embeddings.projection.bias", {D});
  int depth = 0;
  while (wl.has("encoder.layer." + std::to_string(depth) + ".norm1.weight")) ++depth;
  if (depth == 0) throw Error(ErrorKind::Weights, weights_path, "no encoder.layer.0.* tensors");
  if (wl.has("encoder.layer.0.mlp.weights_in.weight"))
    throw Error(ErrorKind::Weights, weights_path, "SwiGLU MLP (DINOv2 giant) is not supported; use small, base or large");
  const auto f1 = wl.shape_of("encoder.layer.0.mlp.fc1.weight");
  if (f1.size() != 2 || f1[1] != D) throw Error(ErrorKind::Weights, weights_path, "encoder.layer.0.mlp.fc1.weight has shape " + shape_str(f1));
  mlp_ = static_cast<int>(f1[0]);
  const std::int64_t M = mlp_;
  for (int i = 0; i < depth; ++i) {
    const std::string p = "encoder.layer." + std::to_string(i) + ".";
    Layer L;
    L.n1w = wl.get(p + "norm1.weight", {D});
    L.n1b = wl.get(p + "norm1.bias", {D});
    for (const char* qkv : {"query", "key", "value"}) {
      std::vector<float> w = wl.get(p + "attention.attention." + qkv + ".weight", {D, D});
      std::vector<float> b = wl.get(p + "attention.attention." + qkv + ".bias", {D});
      L.wqkv.insert(L.wqkv.end(), w.begin(), w.end());
      L.bqkv.insert(L.bqkv.end(), b.begin(), b.end());
    }
    L.wo = wl.get(p + "attention.output.dense.weight", {D, D});
    L.bo = wl.get(p + "attention.output.dense.bias", {D});
    L.ls1 = wl.get(p + "layer_scale1.lambda1", {D});
    L.n2w = wl.get(p + "norm2.weight", {D});
    L.n2b = wl.get(p + "norm2.bias", {D});
    L.w1 = wl.get(p + "mlp.fc1.weight", {M, D});
    L.b1 = wl.get(p + "mlp.fc1.bias", {M});
    L.w2 = wl.get(p + "mlp.fc2.weight", {D, M});
    L.b2 = wl.get(p + "mlp.fc2.bias", {D});
    L.ls2 = wl.get(p + "layer_scale2.lambda1", {D});
    layers_.push_back(std::move(L));
  }
  lnw_ = wl.get("layernorm.weight", {D});
  lnb_ = wl.get("layernorm.bias", {D});
  wl.check_all_used("DINOv2");
  if (layer_ < -1 || layer_ > depth)
    throw Error(ErrorKind::InvalidArgument, "", "dinov2 --layer must be -1 or 0.." + std::to_string(depth));
}

std::string DinoV2::describe() const {
  return "dinov2 (" + path_ + "): ViT D=" + std::to_string(D_) + ", depth " + std::to_string(depth()) + ", heads " +
         std::to_string(heads_) + ", registers " + std::to_string(R_) + ", pos grid " + std::to_string(pos_grid_) + "x" +
         std::to_string(pos_grid_) + (layer_ < 0 ? ", last layer" : ", hidden_states[" + std::to_string(layer_) + "]");
}

double DinoV2::gemm_flops(int gh, int gw) const {
  const double T = 1.0 + R_ + static_cast<double>(gh) * gw, D = D_, M = mlp_;
  const double patch = 2.0 * gh * gw * D * 3 * kPatch * kPatch;
  const double per_layer = 2 * T * D * 3 * D + 2 * T * T * D * 2 + 2 * T * D * D + 2 * 2 * T * D * M;
  return patch + per_layer * static_cast<double>(layers_.size());
}

FeatureMap DinoV2::extract(const ImageView& rgb) {
  const int gh = rgb.height / kPatch, gw = rgb.width / kPatch;
  if (gh < 1 || gw < 1) throw Error(ErrorKind::InvalidArgument, "", "dinov2 needs images of at least 14x14 pixels");
  const int H = rgb.height, W = rgb.width;
  const std::vector<float> img = image_to_chw(rgb, kMean, kStd);
  const std::size_t P = static_cast<std::size_t>(gh) * gw, d = static_cast<std::size_t>(D_);
  const int T = 1 + R_ + static_cast<int>(P);
  const int patch_in = 3 * kPatch * kPatch;
  // Patch embedding: a stride-14 convolution = (patches x 588) * W^T.
  std::vector<float> cols(P * static_cast<std::size_t>(patch_in));
#pragma omp parallel for schedule(static)
  for (int py = 0; py < gh; ++py)
    for (int px = 0; px < gw; ++px) {
      float* c = cols.data() + (static_cast<std::size_t>(py) * gw + px) * patch_in;
      for (int ch = 0; ch < 3; ++ch)
        for (int ky = 0; ky < kPatch; ++ky)
          for (int kx = 0; kx < kPatch; ++kx)
            *c++ = img[static_cast<std::size_t>(ch) * H * W + static_cast<std::size_t>(py * kPatch + ky) * W + px * kPatch + kx];
    }
  std::vector<float> x(static_cast<std::size_t>(T) * d);
  const std::size_t patch0 = static_cast<std::size_t>(1 + R_);
  linear(P, patch_in, D_, cols.data(), patch_w_.data(), patch_b_.data(), x.data() + patch0 * d);
  // Position embeddings: as HF, used as they are only for the checkpoint's grid on a square image.
  std::vector<float> pos_patch;
  const float* pp = pos_.data() + d;
  if (!(static_cast<int>(P) == pos_grid_ * pos_grid_ && H == W)) {
    pos_patch = resize_bicubic_aa(pp, pos_grid_, pos_grid_, D_, gh, gw);
    pp = pos_patch.data();
  }
  for (std::size_t c = 0; c < d; ++c) x[c] = cls_[c] + pos_[c];
  std::copy(reg_.begin(), reg_.end(), x.begin() + static_cast<std::ptrdiff_t>(d));  // registers carry no position
  for (std::size_t i = 0; i < P * d; ++i) x[patch0 * d + i] += pp[i];

  // Activations live in the workspace: the same buffers serve every layer and every frame.
  Workspace& w = ws_;
  w.h.resize(x.size());
  w.qkv.resize(static_cast<std::size_t>(T) * 3 * d);
  w.att.resize(x.size());
  w.o.resize(x.size());
  w.m.resize(static_cast<std::size_t>(T) * static_cast<std::size_t>(mlp_));
  float *h = w.h.data(), *qkv = w.qkv.data(), *att = w.att.data(), *o = w.o.data(), *m = w.m.data();
  const int stop = layer_ < 0 ? depth() : layer_;
  const std::size_t n = static_cast<std::size_t>(T);
  if (stop > 0) layer_norm(n, D_, x.data(), layers_[0].n1w.data(), layers_[0].n1b.data(), h);
  for (int li = 0; li < stop; ++li) {
    const Layer& L = layers_[static_cast<std::size_t>(li)];
    linear(n, D_, 3 * D_, h, L.wqkv.data(), L.bqkv.data(), qkv);
    attention(T, D_, qkv, att, w.attention);
    linear(n, D_, D_, att, L.wo.data(), L.bo.data(), o);
    residual_norm(n, D_, L.ls1.data(), o, x.data(), L.n2w.data(), L.n2b.data(), h);
    linear(n, D_, mlp_, h, L.w1.data(), L.b1.data(), m);
#pragma omp parallel for schedule(static)
    for (int t = 0; t < T; ++t) gelu_erf(m + static_cast<std::size_t>(t) * mlp_, static_cast<std::size_t>(mlp_));
    linear(n, mlp_, D_, m, L.w2.data(), L.b2.data(), o);
    // The second residual also normalises for what comes next: the next layer's norm1 (into h),
    // the final LayerNorm (in place), or nothing for hidden_states[layer].
    if (li + 1 < stop) {
      const Layer& next = layers_[static_cast<std::size_t>(li) + 1];
      residual_norm(n, D_, L.ls2.data(), o, x.data(), next.n1w.data(), next.n1b.data(), h);
    } else if (layer_ < 0) {
      residual_norm(n, D_, L.ls2.data(), o, x.data(), lnw_.data(), lnb_.data(), x.data());
    } else {
      residual_norm(n, D_, L.ls2.data(), o, x.data(), nullptr, nullptr, nullptr);
    }
  }

  FeatureMap fm;
  fm.h = gh;
  fm.w = gw;
  fm.dim = D_;
  fm.extent_h = gh * kPatch;
  fm.extent_w = gw * kPatch;
  fm.cls.assign(x.begin(), x.begin() + static_cast<std::ptrdiff_t>(d));
  fm.registers.assign(x.begin() + static_cast<std::ptrdiff_t>(d), x.begin() + static_cast<std::ptrdiff_t>(patch0 * d));
  fm.data.assign(x.begin() + static_cast<std::ptrdiff_t>(patch0 * d), x.end());
  return fm;
}

std::unique_ptr<Backbone> make_dinov2(const BackboneOptions& o) {
  std::string path = o.weights;
  const std::string hint =
      "download model.safetensors of facebook/dinov2-with-registers-base (or dinov2-small/-base/-large, with or without "
      "registers) from the Hugging Face hub and pass it with --weights FILE, or put it in the Hugging Face cache "
      "($HF_HOME/hub or ~/.cache/huggingface/hub/models--facebook--dinov2-with-registers-base/snapshots/<rev>/model.safetensors)";
  if (path.empty()) {
    std::vector<std::string> c = dinov2_weight_candidates();
    if (c.empty()) throw Error(ErrorKind::Weights, "", "no DINOv2 weights found: " + hint);
    path = c.front();
  }
  return std::make_unique<DinoV2>(resolve_weights_path(path, "dinov2", hint), o.layer);
}

}  // namespace frontier_seg

#include "backbones/dinov2.hpp"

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

// LayerNorm rows into bf16 (the next matmul's source), each row normalised in fp32 in L1 first.
void layer_norm_bf16(std::size_t n, int D, const float* x, const float* g, const float* b, std::uint16_t* y) {
#pragma omp parallel
  {
    std::vector<float> row(static_cast<std::size_t>(D));
#pragma omp for schedule(static)
    for (long long i = 0; i < static_cast<long long>(n); ++i) {
      layer_norm_row(x + static_cast<std::size_t>(i) * D, D, g, b, kLnEps, row.data());
      std::uint16_t* o = y + static_cast<std::size_t>(i) * D;
      for (int c = 0; c < D; ++c) o[c] = dnn::to_bf16(row[static_cast<std::size_t>(c)]);
    }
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

DinoV2::DinoV2(const std::string& weights_path, int layer, Precision precision)
    : path_(weights_path), layer_(layer), bf16_(resolve_precision(precision) == Precision::BF16) {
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
  {
    const std::vector<float> pw = wl.get("embeddings.patch_embeddings.projection.weight", {D, 3, kPatch, kPatch});
    const std::vector<float> pb = wl.get("embeddings.patch_embeddings.projection.bias", {D});
    dnn::Linear::Options po;
    po.bf16 = bf16_;
    patch_ = dnn::Linear(3 * kPatch * kPatch, D_, pw.data(), pb.data(), nullptr, po);
  }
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
    std::vector<float> wqkv, bqkv;
    for (const char* qkv : {"query", "key", "value"}) {
      std::vector<float> w = wl.get(p + "attention.attention." + qkv + ".weight", {D, D});
      std::vector<float> b = wl.get(p + "attention.attention." + qkv + ".bias", {D});
      wqkv.insert(wqkv.end(), w.begin(), w.end());
      bqkv.insert(bqkv.end(), b.begin(), b.end());
    }
    dnn::Linear::Options plain, residual, gelu;
    plain.bf16 = residual.bf16 = gelu.bf16 = bf16_;
    plain.dst_bf16 = bf16_;  // q, k, v feed the bf16 attention
    residual.residual = true;
    gelu.gelu = true;
    gelu.dst_bf16 = bf16_;  // fc1's output is only fc2's source
    L.qkv = dnn::Linear(D_, 3 * D_, wqkv.data(), bqkv.data(), nullptr, plain);
    L.proj = dnn::Linear(D_, D_, wl.get(p + "attention.output.dense.weight", {D, D}).data(),
                         wl.get(p + "attention.output.dense.bias", {D}).data(), wl.get(p + "layer_scale1.lambda1", {D}).data(), residual);
    L.n2w = wl.get(p + "norm2.weight", {D});
    L.n2b = wl.get(p + "norm2.bias", {D});
    L.fc1 = dnn::Linear(D_, mlp_, wl.get(p + "mlp.fc1.weight", {M, D}).data(), wl.get(p + "mlp.fc1.bias", {M}).data(), nullptr, gelu);
    L.fc2 = dnn::Linear(mlp_, D_, wl.get(p + "mlp.fc2.weight", {D, M}).data(), wl.get(p + "mlp.fc2.bias", {D}).data(),
                        wl.get(p + "layer_scale2.lambda1", {D}).data(), residual);
    layers_.push_back(std::move(L));
  }
  lnw_ = wl.get("layernorm.weight", {D});
  lnb_ = wl.get("layernorm.bias", {D});
  wl.check_all_used("DINOv2");
  if (layer_ < -1 || layer_ > depth)
    throw Error(ErrorKind::InvalidArgument, "", "dinov2 --layer must be -1 or 0.." + std::to_string(depth));
}

std::string DinoV2::describe() const {
  return "dinov2 (" + path_ + "): " + (bf16_ ? "bf16" : "fp32") + " ViT D=" + std::to_string(D_) + ", depth " + std::to_string(depth()) + ", heads " +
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
  // Activations live in the workspace: the same buffers serve every layer and every frame.
  Workspace& w = ws_;
  // Patch embedding: a stride-14 convolution = (patches x 588) * W^T.
  w.cols.resize(P * static_cast<std::size_t>(patch_in));
#pragma omp parallel for schedule(static)
  for (int py = 0; py < gh; ++py)
    for (int px = 0; px < gw; ++px) {
      float* c = w.cols.data() + (static_cast<std::size_t>(py) * gw + px) * patch_in;
      for (int ch = 0; ch < 3; ++ch)
        for (int ky = 0; ky < kPatch; ++ky)
          for (int kx = 0; kx < kPatch; ++kx)
            *c++ = img[static_cast<std::size_t>(ch) * H * W + static_cast<std::size_t>(py * kPatch + ky) * W + px * kPatch + kx];
    }
  w.x.resize(static_cast<std::size_t>(T) * d);
  float* x = w.x.data();
  const std::size_t patch0 = static_cast<std::size_t>(1 + R_);
  if (bf16_) {
    w.cols16.resize(w.cols.size());
    dnn::to_bf16(w.cols.size(), w.cols.data(), w.cols16.data());
    patch_.run(static_cast<int>(P), w.cols16.data(), x + patch0 * d);
  } else {
    patch_.run(static_cast<int>(P), w.cols.data(), x + patch0 * d);
  }
  // Position embeddings: as HF, used as they are only for the checkpoint's grid on a square image.
  std::vector<float> pos_patch;
  const float* pp = pos_.data() + d;
  if (!(static_cast<int>(P) == pos_grid_ * pos_grid_ && H == W)) {
    pos_patch = resize_bicubic_aa(pp, pos_grid_, pos_grid_, D_, gh, gw);
    pp = pos_patch.data();
  }
  for (std::size_t c = 0; c < d; ++c) x[c] = cls_[c] + pos_[c];
  std::copy(reg_.begin(), reg_.end(), x + d);  // registers carry no position
  for (std::size_t i = 0; i < P * d; ++i) x[patch0 * d + i] += pp[i];

  const std::size_t n = static_cast<std::size_t>(T);
  if (bf16_) {
    w.qkv16.resize(n * 3 * d);
    w.h16.resize(n * d);
    w.att16.resize(n * d);
    w.m16.resize(n * static_cast<std::size_t>(mlp_));
  } else {
    w.qkv.resize(n * 3 * d);
    w.att.resize(n * d);
    w.h.resize(n * d);
    w.m.resize(n * static_cast<std::size_t>(mlp_));
  }
  void* h = bf16_ ? static_cast<void*>(w.h16.data()) : w.h.data();
  void* m = bf16_ ? static_cast<void*>(w.m16.data()) : w.m.data();
  void* att_src = bf16_ ? static_cast<void*>(w.att16.data()) : w.att.data();
  auto norm = [&](const float* g, const float* b) {
    if (bf16_) layer_norm_bf16(n, D_, x, g, b, w.h16.data());
    else layer_norm(n, D_, x, g, b, w.h.data());
  };
  const int stop = layer_ < 0 ? depth() : layer_;
  for (int li = 0; li < stop; ++li) {
    Layer& L = layers_[static_cast<std::size_t>(li)];
    norm(L.n1w.data(), L.n1b.data());
    if (bf16_) {
      L.qkv.run(T, h, w.qkv16.data());
      w.attention16.run(T, D_, w.qkv16.data(), w.att16.data());
    } else {
      // fp32 keeps our fused attention tiles (score tile -> softmax -> P.V in cache): 18.9 ms per
      // ViT-B layer at 518^2 here, against 19.9 ms for even the bf16 oneDNN path above.
      L.qkv.run(T, h, w.qkv.data());
      attention(T, D_, w.qkv.data(), w.att.data(), w.attention);
    }
    L.proj.run(T, att_src, x);  // x += ls1 * (att Wo^T + bo)
    norm(L.n2w.data(), L.n2b.data());
    L.fc1.run(T, h, m);         // GELU fused
    L.fc2.run(T, m, x);         // x += ls2 * (m W2^T + b2)
  }
  if (layer_ < 0) layer_norm(n, D_, x, lnw_.data(), lnb_.data(), x);

  FeatureMap fm;
  fm.h = gh;
  fm.w = gw;
  fm.dim = D_;
  fm.extent_h = gh * kPatch;
  fm.extent_w = gw * kPatch;
  fm.cls.assign(x, x + d);
  fm.registers.assign(x + d, x + patch0 * d);
  fm.data.assign(x + patch0 * d, x + n * d);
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
  return std::make_unique<DinoV2>(resolve_weights_path(path, "dinov2", hint), o.layer, parse_precision(o.precision));
}

}  // namespace frontier_seg

#include "backbones/mobilenetv2.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <sstream>

#include "backbones/image_tensor.hpp"
#include "backbones/safetensors.hpp"
#include "common/simd_clones.hpp"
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


}  // namespace

namespace {

// o[c] = (1-by)((1-bx) p00[c] + bx p01[c]) + by((1-bx) p10[c] + bx p11[c]) over contiguous channels.
FS_CLONES_AVX2 void blend4(int n, const float* p00, const float* p01, const float* p10,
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

MobileNetV2::MobileNetV2(const std::string& weights_path, int layer, Precision precision)
    : path_(weights_path), layer_(layer), bf16_(resolve_precision(precision) == Precision::BF16) {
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

std::vector<int> MobileNetV2::feature_blocks() const {
  if (layer_ >= 0) return {dim_};
  std::vector<int> b;
  for (int l : kHyperLayers) b.push_back(blocks_[static_cast<std::size_t>(l)].convs.back().cout);
  return b;
}

std::string MobileNetV2::describe() const {
  std::string s = "mobilenetv2 (" + path_ + "): " + (bf16_ ? "bf16, " : "fp32, ");
  s += layer_ < 0 ? "hypercolumn of features.6/13/17, each L2-normalised, stride 8" : "features." + std::to_string(layer_);
  return s + ", D=" + std::to_string(dim_);
}

MobileNetV2::Net MobileNetV2::build_net(int h, int w) const {
  using dnnl::memory;
  using tag = memory::format_tag;
  const memory::data_type f32 = memory::data_type::f32;
  dnnl::engine& eng = dnn::engine();
  dnnl::stream& st = dnn::stream();
  Net net;
  net.h = h;
  net.w = w;
  const int last = layer_ < 0 ? kHyperLayers[2] : layer_;
  // Pass 1: primitive descriptors; each convolution's source is the previous one's destination
  // as oneDNN laid it out, weights and destination in the layout it prefers (tag any).
  // With bf16, the stem and the 1x1 expansions (the most arithmetic) run on the bf16 units, their
  // fp32 sources converted; the 3x3 depthwise filters and the projections stay fp32. Measured
  // against fp32 on real frames (CamVid, YCOR, RUGD, 512^2, hypercolumn NMSE): all-bf16 3.5e-3
  // (a depthwise filter's 9 taps do not average the rounding out), bf16 weights alone with fp32
  // activations 0.8-1.1e-3, depthwise fp32 with the rest bf16 0.7-0.9e-3, this split 0.9-1e-4.
  struct Plan {
    dnnl::convolution_forward::primitive_desc pd;
    const Conv* conv;
    int role;  // 0/1 ping-pong block outputs, 2/3 the mid activations
    int block;
    bool residual, block_end, convert_src;
  };
  std::vector<Plan> plan;
  memory::desc cur({1, 3, h, w}, f32, tag::nchw);
  int ch = h, cw = w, out_role = 0;
  for (int bi = 0; bi <= last; ++bi) {
    const Block& b = blocks_[static_cast<std::size_t>(bi)];
    const int block_out = bi == 0 ? 0 : 1 - out_role;
    for (std::size_t j = 0; j < b.convs.size(); ++j) {
      const Conv& c = b.convs[j];
      const int s = c.k == 3 ? b.stride : 1, pad = c.k / 2;
      const int oh = (ch + 2 * pad - c.k) / s + 1, ow = (cw + 2 * pad - c.k) / s + 1;
      const memory::dims wdims = c.depthwise ? memory::dims{c.cout, 1, 1, c.k, c.k} : memory::dims{c.cout, c.cin, c.k, c.k};
      const bool last_conv = j + 1 == b.convs.size();
      const bool on_bf16 = bf16_ && (bi == 0 || (j == 0 && b.convs.size() == 3));
      const memory::data_type cdt = on_bf16 ? memory::data_type::bf16 : f32;
      // The stem reads the image through net.input (reordered, and converted, from it).
      const bool convert = bi > 0 && cur.data_type() != cdt;
      const memory::desc src = bi == 0 || convert ? memory::desc(cur.dims(), cdt, tag::any) : cur;
      dnnl::post_ops po;
      if (last_conv && b.residual) po.append_sum(1.0f);
      if (c.relu6) po.append_eltwise(1.0f, dnnl::algorithm::eltwise_clip, 0.0f, 6.0f);
      dnnl::primitive_attr attr;
      attr.set_post_ops(po);
      dnnl::convolution_forward::desc d(dnnl::prop_kind::forward_inference, dnnl::algorithm::convolution_direct, src,
                                        memory::desc(wdims, cdt, tag::any), memory::desc({c.cout}, f32, tag::a),
                                        memory::desc({1, c.cout, oh, ow}, f32, tag::any), {s, s}, {pad, pad},
                                        {pad, pad});
      dnnl::convolution_forward::primitive_desc pd(d, attr, eng);
      plan.push_back({pd, &c, last_conv ? block_out : (j == 0 ? 2 : 3), bi, last_conv && b.residual, last_conv, convert});
      cur = pd.dst_desc();
      ch = oh;
      cw = ow;
    }
    out_role = block_out;
  }
  // Pass 2: one buffer per role, as large as its largest activation.
  std::size_t bytes[5] = {0, 0, 0, 0, 0};
  for (const Plan& pl : plan) {
    bytes[pl.role] = std::max(bytes[pl.role], pl.pd.dst_desc().get_size());
    if (pl.convert_src) bytes[4] = std::max(bytes[4], pl.pd.src_desc().get_size());
  }
  for (std::size_t r = 0; r < 5; ++r)
    net.buffers.push_back(memory(memory::desc({static_cast<memory::dim>(std::max<std::size_t>(bytes[r], 1))}, memory::data_type::u8, tag::a), eng));
  net.image = memory({{1, 3, h, w}, f32, tag::nchw}, eng, DNNL_MEMORY_NONE);
  net.input = memory(plan.front().pd.src_desc(), eng);
  net.to_input = dnnl::reorder(net.image, net.input);
  memory src = net.input, block_in = net.input;
  for (const Plan& pl : plan) {
    Net::Step step;
    const Conv& c = *pl.conv;
    if (pl.convert_src) {
      step.convert_src = true;
      step.src_f32 = src;
      src = memory(pl.pd.src_desc(), eng, net.buffers[4].get_data_handle());
      step.to_src = dnnl::reorder(step.src_f32, src);
    }
    step.conv = dnnl::convolution_forward(pl.pd);
    step.dst = memory(pl.pd.dst_desc(), eng, net.buffers[static_cast<std::size_t>(pl.role)].get_data_handle());
    // BatchNorm-folded fp32 weights, reordered (and converted) once into the primitive's layout.
    const memory::dims wdims = c.depthwise ? memory::dims{c.cout, 1, 1, c.k, c.k} : memory::dims{c.cout, c.cin, c.k, c.k};
    memory wplain({wdims, f32, c.depthwise ? tag::goihw : tag::oihw}, eng, const_cast<float*>(c.w.data()));
    memory wts(pl.pd.weights_desc(), eng);
    dnnl::reorder(wplain, wts).execute(st, wplain, wts);
    memory bias({{c.cout}, f32, tag::a}, eng);
    std::copy(c.b.begin(), c.b.end(), static_cast<float*>(bias.get_data_handle()));
    step.args = {{DNNL_ARG_SRC, src}, {DNNL_ARG_WEIGHTS, wts}, {DNNL_ARG_BIAS, bias}, {DNNL_ARG_DST, step.dst}};
    if (pl.pd.scratchpad_desc().get_size() > 0) step.args[DNNL_ARG_SCRATCHPAD] = memory(pl.pd.scratchpad_desc(), eng);
    if (pl.residual) {
      step.residual = true;
      step.residual_src = block_in;
      step.copy_residual = dnnl::reorder(block_in, step.dst);
    }
    if (pl.block_end) {
      int slot = -1;
      if (layer_ < 0) {
        for (int j = 0; j < 3; ++j)
          if (pl.block == kHyperLayers[j]) slot = j;
      } else if (pl.block == layer_) {
        slot = 0;
      }
      if (slot >= 0) {
        const auto dims = pl.pd.dst_desc().dims();
        net.plain.push_back(memory({dims, f32, tag::nchw}, eng));
        step.readout = static_cast<int>(net.plain.size()) - 1;
        step.to_plain = dnnl::reorder(step.dst, net.plain.back());
      }
      block_in = step.dst;
    }
    src = step.dst;
    net.steps.push_back(std::move(step));
  }
  st.wait();
  return net;
}

FeatureMap MobileNetV2::extract(const ImageView& rgb) {
  if (rgb.width < min_input_size() || rgb.height < min_input_size())
    throw Error(ErrorKind::InvalidArgument, "", "mobilenetv2 needs images of at least 32x32 pixels");
  const std::vector<float> image = image_to_chw(rgb, mean_, std_);
  if (!net_ || net_->h != rgb.height || net_->w != rgb.width) net_ = std::make_unique<Net>(build_net(rgb.height, rgb.width));
  Net& net = *net_;
  dnnl::stream& st = dnn::stream();
  net.image.set_data_handle(const_cast<float*>(image.data()));
  net.to_input.execute(st, net.image, net.input);
  for (Net::Step& step : net.steps) {
    if (step.convert_src) step.to_src.execute(st, step.src_f32, step.args[DNNL_ARG_SRC]);
    if (step.residual) step.copy_residual.execute(st, step.residual_src, step.dst);
    step.conv.execute(st, step.args);
    if (step.readout >= 0) step.to_plain.execute(st, step.dst, net.plain[static_cast<std::size_t>(step.readout)]);
  }
  st.wait();
  std::vector<Act> keep;
  for (std::size_t i = 0; i < net.plain.size(); ++i) {
    const auto dims = net.plain[i].get_desc().dims();
    keep.push_back(Act{static_cast<int>(dims[1]), static_cast<int>(dims[2]), static_cast<int>(dims[3]),
                       static_cast<const float*>(net.plain[i].get_data_handle())});
  }
  const Act x = keep.back();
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
  return std::make_unique<MobileNetV2>(path, o.layer, parse_precision(o.precision));
}

}  // namespace frontier_seg

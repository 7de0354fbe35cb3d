#include "backbones/onednn.hpp"

#include <algorithm>
#include <cstring>

#include "backbones/vec_math.hpp"
#include "common/simd_clones.hpp"

#include "frontier_seg/error.hpp"

namespace frontier_seg {

using dnnl::memory;
using tag = dnnl::memory::format_tag;
using dt = dnnl::memory::data_type;

Precision parse_precision(const std::string& s) {
  if (s == "auto") return Precision::Auto;
  if (s == "fp32") return Precision::F32;
  if (s == "bf16") return Precision::BF16;
  throw Error(ErrorKind::InvalidArgument, "", "unknown --precision '" + s + "' (auto, fp32 or bf16)");
}

const char* precision_name(Precision p) {
  switch (p) {
    case Precision::Auto: return "auto";
    case Precision::F32: return "fp32";
    case Precision::BF16: return "bf16";
  }
  return "?";
}

bool native_bf16() {
  const dnnl::cpu_isa isa = dnnl::get_effective_cpu_isa();
  return isa == dnnl::cpu_isa::avx512_core_bf16 || isa == dnnl::cpu_isa::avx512_core_amx;
}

std::string backbone_isa() {
  switch (dnnl::get_effective_cpu_isa()) {
    case dnnl::cpu_isa::sse41: return "sse41";
    case dnnl::cpu_isa::avx: return "avx";
    case dnnl::cpu_isa::avx2: return "avx2";
    case dnnl::cpu_isa::avx2_vnni: return "avx2_vnni";
    case dnnl::cpu_isa::avx512_mic: return "avx512_mic";
    case dnnl::cpu_isa::avx512_mic_4ops: return "avx512_mic_4ops";
    case dnnl::cpu_isa::avx512_core: return "avx512_core";
    case dnnl::cpu_isa::avx512_core_vnni: return "avx512_core_vnni";
    case dnnl::cpu_isa::avx512_core_bf16: return "avx512_core_bf16";
    case dnnl::cpu_isa::avx512_core_amx: return "avx512_core_amx";
    default: return "generic";
  }
}

bool bf16_available() {
  // oneDNN 2.6 has bf16 kernels from AVX-512 up (avx512_core emulates the arithmetic with fp32
  // FMAs); below it, on AVX2 CPUs, it refuses every bf16 primitive ("could not create a primitive
  // descriptor iterator": `--precision bf16` failed there before it ran a frame). Asked of oneDNN
  // itself, with the kinds of bf16 primitive the backbones create: a matmul and a 1x1 convolution.
  static const bool ok = [] {
    try {
      dnnl::matmul::primitive_desc mm(dnnl::matmul::desc(memory::desc({64, 64}, dt::bf16, tag::ab), memory::desc({64, 64}, dt::bf16, tag::any),
                                                         memory::desc({64, 64}, dt::f32, tag::ab)),
                                      dnn::engine());
      dnnl::convolution_forward::primitive_desc conv(
          dnnl::convolution_forward::desc(dnnl::prop_kind::forward_inference, dnnl::algorithm::convolution_direct,
                                          memory::desc({1, 32, 8, 8}, dt::bf16, tag::any), memory::desc({32, 32, 1, 1}, dt::bf16, tag::any),
                                          memory::desc({32}, dt::f32, tag::a), memory::desc({1, 32, 8, 8}, dt::f32, tag::any), {1, 1},
                                          {0, 0}, {0, 0}),
          dnn::engine());
      return true;
    } catch (const dnnl::error&) {
      return false;
    }
  }();
  return ok;
}

std::string precision_warning(const std::string& requested) {
  if (requested != "bf16") return "";
  if (!bf16_available())
    return "--precision bf16: oneDNN has no bf16 kernels on this CPU (ISA " + backbone_isa() +
           "; they start at AVX-512), so the backbone runs fp32 (run.json's backbone.precision records it)";
  if (!native_bf16())
    return "--precision bf16 on a CPU without native bf16 arithmetic (oneDNN ISA " + backbone_isa() +
           "): it is emulated and slow; --precision auto picks fp32 here";
  return "";
}

Precision resolve_precision(Precision p) {
  if (p == Precision::BF16) return bf16_available() ? Precision::BF16 : Precision::F32;
  if (p != Precision::Auto) return p;
  return native_bf16() ? Precision::BF16 : Precision::F32;
}

namespace dnn {

dnnl::engine& engine() {
  static dnnl::engine e(dnnl::engine::kind::cpu, 0);
  return e;
}

dnnl::stream& stream() {
  // One in-order CPU stream; oneDNN's OpenMP runtime runs each primitive on the caller's pool.
  static thread_local dnnl::stream s(engine());
  return s;
}

void to_bf16(std::size_t n, const float* x, std::uint16_t* y) {
#pragma omp parallel for schedule(static) if (n > 65536)
  for (long long i = 0; i < static_cast<long long>(n); ++i) y[i] = to_bf16(x[i]);
}

Linear::Linear(int in, int out, const float* W, const float* b, const float* scale, Options o) : in_(in), out_(out), o_(o) {
  // Bias and scale stay fp32: oneDNN adds them to the fp32 accumulator.
  b_ = memory({{1, out}, dt::f32, tag::ab}, engine());
  std::memcpy(b_.get_data_handle(), b, sizeof(float) * static_cast<std::size_t>(out));
  if (o.residual) {
    scale_ = memory({{1, out}, dt::f32, tag::ab}, engine());
    std::memcpy(scale_.get_data_handle(), scale, sizeof(float) * static_cast<std::size_t>(out));
  }
  // The weights go into the layout oneDNN picks for a typical row count now, at load, so no fp32
  // copy outlives the constructor (ViT-B: 344 MB); every shape then uses that layout as it is.
  const dnnl::matmul::primitive_desc pd = describe(kLayoutRows);
  memory plain({{in_, out_}, dt::f32, tag::ba}, engine(), const_cast<float*>(W));  // PyTorch's out x in = in x out, column-major
  w_ = memory(pd.weights_desc(), engine());
  dnnl::reorder(plain, w_).execute(stream(), plain, w_);
  stream().wait();
}

dnnl::matmul::primitive_desc Linear::describe(int n) const {
  const dt wdt = o_.bf16 ? dt::bf16 : dt::f32;
  const dt ddt = o_.dst_bf16 ? dt::bf16 : dt::f32;
  const memory::desc src({n, in_}, wdt, tag::ab), dst({n, out_}, ddt, tag::ab), bias({1, out_}, dt::f32, tag::ab);
  const memory::desc wmd = w_ ? w_.get_desc() : memory::desc({in_, out_}, wdt, tag::any);
  dnnl::post_ops po;
  if (o_.gelu) po.append_eltwise(1.0f, dnnl::algorithm::eltwise_gelu_erf, 0.0f, 0.0f);
  if (o_.residual) {
    po.append_binary(dnnl::algorithm::binary_mul, memory::desc({1, out_}, dt::f32, tag::ab));
    po.append_sum(1.0f);
  }
  dnnl::primitive_attr attr;
  attr.set_post_ops(po);
  attr.set_scratchpad_mode(dnnl::scratchpad_mode::user);
  return dnnl::matmul::primitive_desc(dnnl::matmul::desc(src, wmd, bias, dst), attr, engine());
}

Linear::Prim& Linear::prim_for(int n) {
  auto it = prims_.find(n);
  if (it != prims_.end()) return it->second;
  const dnnl::matmul::primitive_desc pd = describe(n);
  Prim p{dnnl::matmul(pd), memory(pd.src_desc(), engine(), DNNL_MEMORY_NONE), memory(pd.dst_desc(), engine(), DNNL_MEMORY_NONE),
         memory(pd.scratchpad_desc(), engine()), {}};
  p.args = {{DNNL_ARG_SRC, p.src}, {DNNL_ARG_WEIGHTS, w_}, {DNNL_ARG_BIAS, b_}, {DNNL_ARG_DST, p.dst}, {DNNL_ARG_SCRATCHPAD, p.scratch}};
  if (o_.residual) p.args[DNNL_ARG_ATTR_MULTIPLE_POST_OP(o_.gelu ? 1 : 0) | DNNL_ARG_SRC_1] = scale_;
  return prims_.emplace(n, std::move(p)).first->second;
}

void Linear::run(int n, const void* x, void* y) {
  Prim& p = prim_for(n);
  p.src.set_data_handle(const_cast<void*>(x));
  p.dst.set_data_handle(y);
  p.prim.execute(stream(), p.args);
  stream().wait();
}

namespace {
// y = bf16(a * x), round to nearest even; for finite x (softmax rows), so without the NaN case
// and vectorised in the clones.
FS_CLONES_AVX512_AVX2 void scaled_to_bf16(std::size_t n, const float* x, float a,
                                                                                 std::uint16_t* y) {
  for (std::size_t i = 0; i < n; ++i) {
    const float f = a * x[i];
    std::uint32_t u;
    std::memcpy(&u, &f, 4);
    y[i] = static_cast<std::uint16_t>((u + 0x7fffu + ((u >> 16) & 1u)) >> 16);
  }
}
}  // namespace

Attention::Prims Attention::make(int rows) const {
  const memory::dim H = D_ / 64, B = rows, T = T_, ld = 3 * static_cast<memory::dim>(D_);
  // Strided views of the projections: head h is columns [64h, 64h+64) of q, k and v.
  const memory::desc q({H, B, 64}, dt::bf16, memory::dims{64, ld, 1});
  const memory::desc k({H, 64, T}, dt::bf16, memory::dims{64, 1, ld});
  const memory::desc v({H, T, 64}, dt::bf16, memory::dims{64, ld, 1});
  const memory::desc sc({H, B, T}, dt::f32, tag::abc), pr({H, B, T}, dt::bf16, tag::abc);
  const memory::desc o({H, B, 64}, dt::bf16, memory::dims{64, D_, 1});
  dnnl::primitive_attr scaled;
  scaled.set_output_scales(0, {0.125f});  // 1 / sqrt(64)
  Prims p;
  p.qk = dnnl::matmul(dnnl::matmul::primitive_desc(dnnl::matmul::desc(q, k, sc), scaled, engine()));
  p.pv = dnnl::matmul(dnnl::matmul::primitive_desc(dnnl::matmul::desc(pr, v, o), engine()));
  p.q = memory(q, engine(), DNNL_MEMORY_NONE);
  p.k = memory(k, engine(), DNNL_MEMORY_NONE);
  p.v = memory(v, engine(), DNNL_MEMORY_NONE);
  p.o = memory(o, engine(), DNNL_MEMORY_NONE);
  p.s = memory(sc, engine(), DNNL_MEMORY_NONE);
  p.p = memory(pr, engine(), DNNL_MEMORY_NONE);
  return p;
}

void Attention::run(int T, int D, const std::uint16_t* qkv, std::uint16_t* out) {
  if (T != T_ || D != D_) {
    T_ = T;
    D_ = D;
    // 64 queries of every head per step: the score block (heads x 64 x T fp32, ~4 MB for ViT-B
    // at 518^2) stays in L3 between the two matmuls and the softmax.
    block_ = std::min(T, 64);
    full_ = make(block_);
    if (T % block_) tail_ = make(T % block_);
    scores_.resize(static_cast<std::size_t>(D / 64) * block_ * T);
    probs_.resize(scores_.size());
  }
  const int H = D / 64;
  const std::size_t ld = 3 * static_cast<std::size_t>(D);
  auto* qkv_mut = const_cast<std::uint16_t*>(qkv);
  for (Prims* p : {&full_, &tail_}) {  // what every block shares
    if (!p->qk) continue;
    p->k.set_data_handle(qkv_mut + D);
    p->v.set_data_handle(qkv_mut + 2 * static_cast<std::size_t>(D));
    p->s.set_data_handle(scores_.data());
    p->p.set_data_handle(probs_.data());
  }
  for (int q0 = 0; q0 < T; q0 += block_) {
    const int rows = std::min(block_, T - q0);
    Prims& p = rows == block_ ? full_ : tail_;
    p.q.set_data_handle(qkv_mut + static_cast<std::size_t>(q0) * ld);
    p.o.set_data_handle(out + static_cast<std::size_t>(q0) * D);
    p.qk.execute(stream(), {{DNNL_ARG_SRC, p.q}, {DNNL_ARG_WEIGHTS, p.k}, {DNNL_ARG_DST, p.s}});
    stream().wait();
    const long long n_rows = static_cast<long long>(H) * rows;
#pragma omp parallel for schedule(static)
    for (long long r = 0; r < n_rows; ++r) {
      float* row = scores_.data() + static_cast<std::size_t>(r) * T;
      float inv = 0;
      softmax_numerators(1, T, static_cast<std::size_t>(T), row, &inv);
      scaled_to_bf16(static_cast<std::size_t>(T), row, inv, probs_.data() + static_cast<std::size_t>(r) * T);
    }
    p.pv.execute(stream(), {{DNNL_ARG_SRC, p.p}, {DNNL_ARG_WEIGHTS, p.v}, {DNNL_ARG_DST, p.o}});
    stream().wait();
  }
}

}  // namespace dnn
}  // namespace frontier_seg

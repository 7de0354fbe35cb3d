#pragma once
// The learned backbones' compute engine: oneDNN primitives, created once per shape and cached,
// with weights reordered once into the layout the primitive prefers.
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

#include <oneapi/dnnl/dnnl.hpp>

#include "frontier_seg/backbone.hpp"

namespace frontier_seg {

/// How a backbone computes: fp32 throughout, or bfloat16 weights and activations on the CPU's
/// bf16 dot-product / matrix units with fp32 accumulation (LayerNorm, softmax and statistics fp32).
enum class Precision { Auto, F32, BF16 };

/// "auto" | "fp32" | "bf16"; throws Error(InvalidArgument) for anything else.
Precision parse_precision(const std::string& s);
const char* precision_name(Precision p);
/// Auto -> bf16 when native (native_bf16() of backbone.hpp), else fp32; BF16 -> fp32 where oneDNN
/// has no bf16 kernels (bf16_available()).
Precision resolve_precision(Precision p);

namespace dnn {

dnnl::engine& engine();
dnnl::stream& stream();

/// bfloat16 of a float, round to nearest even (NaN kept a NaN).
inline std::uint16_t to_bf16(float f) {
  std::uint32_t u;
  __builtin_memcpy(&u, &f, 4);
  if ((u & 0x7fffffffu) > 0x7f800000u) return static_cast<std::uint16_t>((u >> 16) | 0x40);
  u += 0x7fffu + ((u >> 16) & 1u);
  return static_cast<std::uint16_t>(u >> 16);
}
void to_bf16(std::size_t n, const float* x, std::uint16_t* y);

/// y (n x out) = post(x (n x in) · Wᵀ + b) with W given row-major out x in (PyTorch's Linear).
/// Optional fused post-ops, in this order: exact (erf) GELU; then a per-column scale s and the
/// sum y = s ⊙ (x·Wᵀ + b) + y_old (the LayerScale residual, written in place into y).
/// Source and destination data types are fixed at construction.
class Linear {
 public:
  struct Options {
    bool bf16 = false;       ///< weights and source in bf16
    bool gelu = false;
    bool residual = false;   ///< y = scale ⊙ (x·Wᵀ + b) + y, y fp32
    bool dst_bf16 = false;   ///< destination in bf16 (for a following bf16 Linear)
  };
  Linear() = default;
  Linear(int in, int out, const float* W, const float* b, const float* scale, Options o);
  /// x: n x in (float or bf16 as Options::bf16), y: n x out (float, or bf16 with dst_bf16).
  void run(int n, const void* x, void* y);
  int in() const { return in_; }
  int out() const { return out_; }

 private:
  struct Prim {
    dnnl::matmul prim;
    dnnl::memory src, dst, scratch;  // src/dst wrap the caller's buffers (set_data_handle per call)
    std::unordered_map<int, dnnl::memory> args;
  };
  static constexpr int kLayoutRows = 1024;
  dnnl::matmul::primitive_desc describe(int n) const;  // n rows; the weights' layout once fixed
  Prim& prim_for(int n);
  int in_ = 0, out_ = 0;
  Options o_;
  dnnl::memory w_, b_, scale_;
  std::map<int, Prim> prims_;
};

/// Multi-head self-attention in bf16 on oneDNN batched matmuls (heads 64 wide): for each block of
/// queries, S = Q Kᵀ / 8 over all heads at once (fp32), softmax rows in fp32 (P in bf16), O = P V
/// written into the bf16 source of the output projection. qkv: T x 3D bf16 (q | k | v).
class Attention {
 public:
  void run(int T, int D, const std::uint16_t* qkv, std::uint16_t* out);

 private:
  struct Prims {
    dnnl::matmul qk, pv;
    dnnl::memory q, k, s, p, v, o;
  };
  Prims make(int rows) const;
  int T_ = 0, D_ = 0, block_ = 0;
  Prims full_, tail_;
  std::vector<float> scores_;
  std::vector<std::uint16_t> probs_;
};

}  // namespace dnn
}  // namespace frontier_seg

#pragma once
// The distance products of k-means' assignment (kmeans(), its bounded Lloyd loop): blocks of
// points times all centres as oneDNN matmuls, each executed on the calling thread.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "backbones/onednn.hpp"

namespace frontier_seg::km {

// Rows of points per sgemm block: keeps the distance block (rows x k floats) in cache-friendly size.
constexpr std::size_t kBlock = 1024;

// The products -2 x_i . c_j of a block of points with all centres, as one oneDNN matmul executed
// on the calling thread (inside our parallel loop oneDNN runs single-threaded), so a block's result
// does not depend on which thread runs it. oneDNN measured 1.8x OpenBLAS's single-threaded sgemm
// at the window's shape (29 blocks of 1024 x 448 by 100 centres: 9.5 vs 17.2 ms).
class BlockProducts {
 public:
  // For n points in blocks of kBlock: one primitive for the full blocks, one for the last, whose
  // rows are rounded up to a multiple of kTailStep (zero rows added). oneDNN keeps every
  // primitive it creates in its cache (LRU of 1024), and a stream's windows each had a last block
  // of their own size: 1000 frames at --window 10 kept ~8 MB of such kernels. Rounded, the
  // shapes are few (kBlock / kTailStep per d and K); the products of the real rows are unchanged.
  BlockProducts(std::size_t n, std::size_t d, std::size_t m, const float* c) : d_(d), m_(m), c_(c) {
    if (n >= kBlock) full_ = make(kBlock);
    if (n % kBlock) {
      tail_rows_ = std::min(kBlock, (n % kBlock + kTailStep - 1) / kTailStep * kTailStep);
      tail_ = tail_rows_ == kBlock && n >= kBlock ? full_ : make(tail_rows_);
    }
    max_rows_ = n >= kBlock ? kBlock : tail_rows_;
  }
  /// Rows of the dist buffer run() writes: kBlock, or the rounded last block when n < kBlock.
  std::size_t max_rows() const { return max_rows_; }
  // dist (rows x m) = -2 x c^T. Each thread passes its own scratchpad (concurrent executions of
  // one primitive must not share oneDNN's).
  // `pad`: the caller's buffer for the rounded last block's rows.
  void run(std::size_t rows, const float* x, float* dist, std::vector<std::uint8_t>& scratch, std::vector<float>& pad) const {
    const Prim& p = rows == kBlock ? full_ : tail_;
    if (rows != kBlock && rows != tail_rows_) {
      pad.assign(tail_rows_ * d_, 0.0f);
      std::copy(x, x + rows * d_, pad.begin());
      x = pad.data();
    }
    using dnnl::memory;
    if (scratch.size() < p.scratch.get_size()) scratch.resize(p.scratch.get_size());
    memory src(p.src, dnn::engine(), const_cast<float*>(x)), wei(p.wei, dnn::engine(), const_cast<float*>(c_));
    memory dst(p.dst, dnn::engine(), dist), sp(p.scratch, dnn::engine(), scratch.data());
    p.prim.execute(dnn::stream(), {{DNNL_ARG_SRC, src}, {DNNL_ARG_WEIGHTS, wei}, {DNNL_ARG_DST, dst}, {DNNL_ARG_SCRATCHPAD, sp}});
    dnn::stream().wait();
  }

 private:
  struct Prim {
    dnnl::matmul prim;
    dnnl::memory::desc src, wei, dst, scratch;
  };
  Prim make(std::size_t rows) const {
    using dnnl::memory;
    using tag = memory::format_tag;
    const auto r = static_cast<memory::dim>(rows), d = static_cast<memory::dim>(d_), m = static_cast<memory::dim>(m_);
    const memory::desc src({r, d}, memory::data_type::f32, tag::ab), wei({d, m}, memory::data_type::f32, tag::ba),
        dst({r, m}, memory::data_type::f32, tag::ab);
    dnnl::primitive_attr attr;
    attr.set_output_scales(0, {-2.0f});
    attr.set_scratchpad_mode(dnnl::scratchpad_mode::user);
    dnnl::matmul::primitive_desc pd(dnnl::matmul::desc(src, wei, dst), attr, dnn::engine());
    return {dnnl::matmul(pd), src, wei, dst, pd.scratchpad_desc()};
  }
  static constexpr std::size_t kTailStep = 64;
  std::size_t d_, m_;
  const float* c_;
  std::size_t tail_rows_ = 0, max_rows_ = 0;
  Prim full_, tail_;
};

// Squared distances from the products: dist[i*m + j] = max(0, |x_i|^2 + |c_j|^2 - 2 x_i . c_j).
inline void add_norms(std::size_t rows, std::size_t m, const float* xn, const float* cn, float* dist) {
  for (std::size_t i = 0; i < rows; ++i) {
    float* r = dist + i * m;
    for (std::size_t j = 0; j < m; ++j) r[j] = std::max(0.0f, r[j] + xn[i] + cn[j]);
  }
}


// One parallel loop over blocks of points, each on one thread with a single-threaded product and
// the argmin while the block's distances are in cache: no fork/join per block, and labels that do
// not depend on the thread count. on_row(i, row) sees point i's k squared distances. Returns the
// (weighted) inertia, the blocks' sums added in order.
template <class OnRow>
double assign_rows(std::size_t n, std::size_t d, const float* x, const float* xn, const float* w, std::size_t k,
                   const float* c, const float* cn, std::int32_t* labels, float* mind, OnRow on_row) {
  const long long blocks = static_cast<long long>((n + kBlock - 1) / kBlock);
  std::vector<double> block_inertia(static_cast<std::size_t>(blocks), 0.0);
  const BlockProducts products(n, d, k, c);
#pragma omp parallel
  {
    std::vector<float> dist(products.max_rows() * k), pad;
    std::vector<std::uint8_t> scratch;
#pragma omp for schedule(dynamic, 1)
    for (long long bi = 0; bi < blocks; ++bi) {
      const std::size_t b = static_cast<std::size_t>(bi) * kBlock, rows = std::min(kBlock, n - b);
      products.run(rows, x + b * d, dist.data(), scratch, pad);
      add_norms(rows, k, xn + b, cn, dist.data());
      double in = 0;
      for (std::size_t i = 0; i < rows; ++i) {
        const float* r = dist.data() + i * k;
        std::size_t best = 0;
        for (std::size_t j = 1; j < k; ++j)
          if (r[j] < r[best]) best = j;
        labels[b + i] = static_cast<std::int32_t>(best);
        mind[b + i] = r[best];
        in += w ? static_cast<double>(w[b + i]) * r[best] : r[best];
        on_row(b + i, r);
      }
      block_inertia[static_cast<std::size_t>(bi)] = in;
    }
  }
  double inertia = 0;
  for (double v : block_inertia) inertia += v;
  return inertia;
}

}  // namespace frontier_seg::km

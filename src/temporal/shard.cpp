#include "temporal/shard.hpp"

#include <algorithm>

namespace frontier_seg {

int Shard::producer(std::size_t i) const {
  for (std::size_t r = bounds.size() - 2; r > 0; --r)
    if (i >= bounds[r]) return static_cast<int>(r);
  return 0;
}

// Measured with one thread on 160 CamVid frames, a window's local k-means against the frames' own
// work (decoding, superpixels, features, pooling). MobileNetV2: 1.36-1.74 s against 5.8-6.1 s at
// windows of 20-160 frames (0.23-0.30, not monotone in the window: the Lloyd iterations depend on
// the data; 0.25 at the default 100) — 0.19 when the frames cost more (before stop 40's PNG
// decoder among others), which left rank 0 (the 100-frame window) 0.22 s behind rank 1 at the
// global stage on 2 ranks, 0.09-0.11 s with 0.25. The colour backbone: 0.47-0.53 s against
// 3.9 s (0.12-0.14; 0.03 when its texture features cost 6x more). A DINOv2 ViT-B frame costs
// ~16x a MobileNetV2 one and its 768-d descriptors ~1.7x the k-means work: ~0.02.
double local_clustering_share(const std::string& backbone) {
  return backbone == "mobilenetv2" ? 0.25 : backbone == "color" ? 0.13 : 0.02;
}

// Equal cost rather than equal frames: with 160 frames in windows of 100 on 2 ranks, blocks of 80
// left rank 1 idle for ~1.2 s while rank 0 clustered the longer window; this split gives rank 0
// frames 0-74. A frame's features do not depend on the rank that computes it, so the split never
// changes the labels.
std::vector<std::size_t> balanced_bounds(std::size_t total, std::size_t w, int ranks, double share) {
  // Prefix cost of frames [0, x): x, plus share times the length of the windows starting before x.
  auto cost = [&](std::size_t x) {
    return static_cast<double>(x) + share * static_cast<double>(std::min((x + w - 1) / w * w, total));
  };
  const std::size_t n = static_cast<std::size_t>(ranks);
  std::vector<std::size_t> b(n + 1, total);
  b[0] = 0;
  for (std::size_t r = 1; r < n; ++r) {
    const double target = cost(total) * static_cast<double>(r) / static_cast<double>(n);
    std::size_t lo = b[r - 1], hi = total;  // the first x with cost(x) >= target
    while (lo < hi) {
      const std::size_t mid = lo + (hi - lo) / 2;
      if (cost(mid) >= target)
        hi = mid;
      else
        lo = mid + 1;
    }
    b[r] = lo > b[r - 1] && target - cost(lo - 1) < cost(lo) - target ? lo - 1 : lo;  // the nearer of the two
  }
  return b;
}

Shard make_shard(std::size_t total, std::size_t w, int rank, int ranks, double share) {
  Shard s;
  if (ranks == 1) return s;
  const std::size_t r = static_cast<std::size_t>(rank);
  s.bounds = balanced_bounds(total, w, ranks, share);
  s.begin = s.bounds[r];
  const std::size_t w0 = (s.begin + w - 1) / w;
  s.first_window = static_cast<int>(w0);
  if (rank < ranks - 1) {
    s.end = s.bounds[r + 1];
    const std::size_t w1 = std::max(w0, (s.end + w - 1) / w);
    s.end_window = static_cast<int>(w1);
    s.end_frame = w1 * w;
  }
  // A rank whose block holds no window's first frame owns nothing: all its frames are foreign.
  s.first_frame = std::min(w0 * w, s.end);
  if (s.first_window == s.end_window) s.end_frame = s.first_frame;
  return s;
}

}  // namespace frontier_seg

#include <gtest/gtest.h>

#include <opencv2/core.hpp>

#include "descriptors/pooling.hpp"
#include "descriptors/region_descriptor.hpp"
#include "superpixels/slic.hpp"
#include "test_util.hpp"

using namespace frontier_seg;

namespace {

// Random blobby segment map: Voronoi cells of random seeds.
std::vector<std::int32_t> random_segments(int H, int W, int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> ux(0, W - 1), uy(0, H - 1);
  std::vector<std::pair<int, int>> c(static_cast<std::size_t>(n));
  for (auto& p : c) p = {ux(rng), uy(rng)};
  std::vector<std::int32_t> lab(static_cast<std::size_t>(H) * W);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      int best = 0;
      long bd = 1L << 60;
      for (int i = 0; i < n; ++i) {
        const long dx = x - c[static_cast<std::size_t>(i)].first, dy = y - c[static_cast<std::size_t>(i)].second;
        if (dx * dx + dy * dy < bd) {
          bd = dx * dx + dy * dy;
          best = i;
        }
      }
      lab[static_cast<std::size_t>(y) * W + x] = best;
    }
  cv::Mat m(H, W, CV_32S, lab.data());
  compact_labels(m);
  return lab;
}

struct PoolCase {
  int H, W, n, h, w, ext_h, ext_w, D;
};

}  // namespace

class PoolingVsNaive : public ::testing::TestWithParam<PoolCase> {};

TEST_P(PoolingVsNaive, MatchesPerPixelUpsampling) {
  const PoolCase c = GetParam();
  std::vector<std::int32_t> lab = random_segments(c.H, c.W, c.n, 7);
  int n = 0;
  for (auto v : lab) n = std::max(n, v + 1);
  std::vector<float> f = fst::random_floats(static_cast<std::size_t>(c.h) * c.w * c.D, 11);
  SegmentWeights sw = segment_grid_weights(c.H, c.W, lab.data(), n, c.h, c.w, c.ext_w, c.ext_h);
  std::vector<float> fast(static_cast<std::size_t>(n) * c.D), slow(fast.size());
  pool_features(sw, c.D, f.data(), fast.data());
  pool_features_naive(c.H, c.W, lab.data(), n, c.h, c.w, c.ext_w, c.ext_h, c.D, f.data(), slow.data());
  EXPECT_LT(fst::nmse(fast.data(), slow.data(), fast.size()), 1e-10);
  for (int s = 0; s < n; ++s) {
    double sum = 0;
    for (int j = sw.row_ptr[static_cast<std::size_t>(s)]; j < sw.row_ptr[static_cast<std::size_t>(s) + 1]; ++j)
      sum += sw.weight[static_cast<std::size_t>(j)];
    EXPECT_NEAR(sum, 1.0, 1e-5) << "segment " << s;
  }
}

INSTANTIATE_TEST_SUITE_P(Grids, PoolingVsNaive,
                         ::testing::Values(PoolCase{64, 64, 12, 8, 8, 64, 64, 5},      // stride 8, exact cover
                                           PoolCase{70, 70, 20, 5, 5, 70, 70, 7},      // stride 14 ViT grid
                                           PoolCase{75, 61, 9, 5, 4, 70, 56, 3},       // uncovered border
                                           PoolCase{40, 90, 30, 3, 11, 40, 90, 16},    // non-square
                                           PoolCase{32, 32, 1, 1, 1, 32, 32, 4}),      // one cell
                         [](const ::testing::TestParamInfo<PoolCase>& i) {
                           const PoolCase& c = i.param;
                           return std::to_string(c.H) + "x" + std::to_string(c.W) + "_grid" + std::to_string(c.h) + "x" +
                                  std::to_string(c.w) + "_D" + std::to_string(c.D);
                         });

TEST(Pooling, MergedEqualsPoolingOfUnion) {
  const int H = 48, W = 56, h = 6, w = 7, D = 6;
  std::vector<std::int32_t> lab = random_segments(H, W, 15, 3);
  int n = 0;
  for (auto v : lab) n = std::max(n, v + 1);
  std::vector<float> f = fst::random_floats(static_cast<std::size_t>(h) * w * D, 5);
  SegmentWeights sw = segment_grid_weights(H, W, lab.data(), n, h, w, W, H);
  std::vector<float> pooled(static_cast<std::size_t>(n) * D);
  pool_features(sw, D, f.data(), pooled.data());
  // Merge segments into 3 groups by id mod 3; compare with pooling the merged map directly.
  std::vector<std::int32_t> group(static_cast<std::size_t>(n));
  for (int s = 0; s < n; ++s) group[static_cast<std::size_t>(s)] = s % 3;
  std::vector<float> merged(3 * D), direct(3 * D);
  merge_pooled(static_cast<std::size_t>(n), D, pooled.data(), sw.pixels.data(), group.data(), 3, merged.data());
  std::vector<std::int32_t> lab3(lab.size());
  for (std::size_t i = 0; i < lab.size(); ++i) lab3[i] = lab[i] % 3;
  pool_features_naive(H, W, lab3.data(), 3, h, w, W, H, D, f.data(), direct.data());
  EXPECT_LT(fst::nmse(merged.data(), direct.data(), merged.size()), 1e-10);
}

TEST(Descriptors, BlendWeightsAndNormalisation) {
  const int D = 4;
  std::vector<float> p = {3, 0, 0, 0};
  std::vector<float> cls = {0, 2, 0, 0};
  std::vector<float> reg = {0, 0, 5, 0, 0, 0, 0, 5};
  DescriptorParams dp;
  dp.register_weight = 0.25f;
  dp.cls_weight = 0.25f;
  GlobalTokens tok{cls.data(), reg.data(), 2};
  std::vector<float> out(D);
  finalize_descriptors(1, D, p.data(), tok, dp, true, out.data());
  // The query is orthogonal to both registers: equal attention, read-out (0,0,.5,.5) normalised.
  const float r = 0.25f / std::sqrt(2.0f);
  std::vector<float> expect = {0.5f, 0.25f, r, r};
  double nrm = 0;
  for (float v : expect) nrm += v * v;
  for (int c = 0; c < D; ++c) EXPECT_NEAR(out[static_cast<std::size_t>(c)], expect[static_cast<std::size_t>(c)] / std::sqrt(nrm), 1e-6);
  // Without tokens the descriptor is the normalised pooled feature.
  finalize_descriptors(1, D, p.data(), GlobalTokens{}, dp, true, out.data());
  EXPECT_NEAR(out[0], 1.0f, 1e-6);
}

// Per-part weights scale the pooled feature and the global token before either is normalised,
// as if the backbone had weighted its concatenated layers; all-ones changes nothing.
TEST(Descriptors, LayerWeightsScalePartsBeforeNormalisation) {
  const int D = 5;  // parts of 2 and 3 channels
  const std::size_t n = 4;
  std::vector<float> pooled = fst::random_floats(n * D, 21), cls = fst::random_floats(D, 22);
  DescriptorParams dp;
  dp.register_weight = 0;
  dp.cls_weight = 0.2f;
  const std::vector<float> scale = {2, 2, 0.5f, 0.5f, 0.5f}, ones(D, 1.0f);
  for (const bool normalize : {true, false}) {
    std::vector<float> got(n * D), want(n * D), plain(n * D), unit(n * D);
    finalize_descriptors(n, D, pooled.data(), GlobalTokens{cls.data(), nullptr, 0}, dp, normalize, got.data(), scale.data());
    std::vector<float> sp(pooled), sc(cls);
    for (std::size_t i = 0; i < n * D; ++i) sp[i] *= scale[i % D];
    for (int c = 0; c < D; ++c) sc[static_cast<std::size_t>(c)] *= scale[static_cast<std::size_t>(c)];
    finalize_descriptors(n, D, sp.data(), GlobalTokens{sc.data(), nullptr, 0}, dp, normalize, want.data());
    EXPECT_LT(fst::nmse(got.data(), want.data(), got.size()), 1e-12) << "normalize " << normalize;
    finalize_descriptors(n, D, pooled.data(), GlobalTokens{cls.data(), nullptr, 0}, dp, normalize, plain.data());
    finalize_descriptors(n, D, pooled.data(), GlobalTokens{cls.data(), nullptr, 0}, dp, normalize, unit.data(), ones.data());
    EXPECT_EQ(plain, unit);
    EXPECT_GT(fst::nmse(got.data(), plain.data(), got.size()), 1e-4) << "the weights changed nothing";
  }
}

// Our SLICO against OpenCV's on real frames: boundary recall and undersegmentation error with
// respect to the CamVid ground truth must be no worse (small tolerance), labels compact and
// connected.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <chrono>
#include <map>
#include <queue>
#include <random>

#include "common/simd_warnings.hpp"
#include "superpixels/fast_slico.hpp"
#include "superpixels/lab8.hpp"
#include "superpixels/slic.hpp"
#include "test_util.hpp"

using namespace frontier_seg;
namespace fs = std::filesystem;

namespace {

// Fraction of ground-truth boundary pixels within 2 pixels of a superpixel boundary.
double boundary_recall(const cv::Mat& sp, const cv::Mat& gt) {
  auto edges = [](const cv::Mat& m) {
    cv::Mat e(m.size(), CV_8U, cv::Scalar(0));
    for (int y = 0; y < m.rows; ++y)
      for (int x = 0; x < m.cols; ++x) {
        const int v = m.at<int>(y, x);
        if ((x + 1 < m.cols && m.at<int>(y, x + 1) != v) || (y + 1 < m.rows && m.at<int>(y + 1, x) != v)) e.at<uchar>(y, x) = 255;
      }
    return e;
  };
  cv::Mat es = edges(sp), eg = edges(gt), near;
  cv::dilate(es, near, cv::Mat::ones(5, 5, CV_8U));
  const double total = cv::countNonZero(eg);
  cv::Mat hit;
  cv::bitwise_and(eg, near, hit);
  return total > 0 ? cv::countNonZero(hit) / total : 1.0;
}

// Undersegmentation error (Neubert & Protzel): sum over gt segments and overlapping superpixels of
// min(inside, outside), over the image size.
double undersegmentation(const cv::Mat& sp, const cv::Mat& gt, int n_sp) {
  std::map<std::pair<int, int>, int> overlap;
  std::vector<int> size(static_cast<std::size_t>(n_sp), 0);
  for (int y = 0; y < sp.rows; ++y)
    for (int x = 0; x < sp.cols; ++x) {
      ++overlap[{gt.at<int>(y, x), sp.at<int>(y, x)}];
      ++size[static_cast<std::size_t>(sp.at<int>(y, x))];
    }
  double e = 0;
  for (const auto& kv : overlap) e += std::min(kv.second, size[static_cast<std::size_t>(kv.first.second)] - kv.second);
  return e / static_cast<double>(sp.total());
}

bool connected(const cv::Mat& sp, int n) {
  std::vector<int> comps(static_cast<std::size_t>(n), 0);
  cv::Mat seen(sp.size(), CV_8U, cv::Scalar(0));
  for (int y = 0; y < sp.rows; ++y)
    for (int x = 0; x < sp.cols; ++x) {
      if (seen.at<uchar>(y, x)) continue;
      const int v = sp.at<int>(y, x);
      if (++comps[static_cast<std::size_t>(v)] > 1) return false;
      std::queue<cv::Point> q;
      q.push({x, y});
      seen.at<uchar>(y, x) = 1;
      while (!q.empty()) {
        cv::Point p = q.front();
        q.pop();
        const cv::Point nb[4] = {{p.x + 1, p.y}, {p.x - 1, p.y}, {p.x, p.y + 1}, {p.x, p.y - 1}};
        for (const auto& r : nb) {
          if (r.x >= 0 && r.y >= 0 && r.x < sp.cols && r.y < sp.rows && !seen.at<uchar>(r) && sp.at<int>(r) == v) {
            seen.at<uchar>(r) = 1;
            q.push(r);
          }
        }
      }
    }
  return true;
}

}  // namespace

// Every 8-bit colour (all 2^24, one 4096 x 4096 image) through our Lab tables and through
// OpenCV's, on each path this CPU runs: the superpixels' input must be OpenCV's to the byte.
// Short runs too, for the vector loop's tail.
TEST(Lab8, EveryColourAsOpenCV) {
  cv::Mat bgr(4096, 4096, CV_8UC3);
  for (int y = 0; y < 4096; ++y)
    for (int x = 0; x < 4096; ++x) {
      const std::uint32_t v = static_cast<std::uint32_t>(y) * 4096 + static_cast<std::uint32_t>(x);
      bgr.at<cv::Vec3b>(y, x) = cv::Vec3b(static_cast<uchar>(v), static_cast<uchar>(v >> 8), static_cast<uchar>(v >> 16));
    }
  cv::Mat ref;
  cv::cvtColor(bgr, ref, cv::COLOR_BGR2Lab);
  if (!bgr8_to_lab8_has_vector_path()) std::printf("[  SKIPPED ] the AVX2 path: this CPU lacks avx2\n");
  for (bool vector : {false, true}) {
    if (vector && !bgr8_to_lab8_has_vector_path()) continue;
    SCOPED_TRACE(vector ? "AVX2 path" : "scalar path");
    cv::Mat ours(bgr.size(), CV_8UC3), diff;
    bgr8_to_lab8(bgr.total(), bgr.ptr<std::uint8_t>(), ours.ptr<std::uint8_t>(), vector);
    cv::absdiff(ref.reshape(1), ours.reshape(1), diff);
    EXPECT_EQ(cv::countNonZero(diff), 0) << "bytes differing from cv::cvtColor(COLOR_BGR2Lab)";
    for (int n = 1; n <= 40; ++n) {
      std::vector<std::uint8_t> out(3 * static_cast<std::size_t>(n));
      bgr8_to_lab8(static_cast<std::size_t>(n), bgr.ptr<std::uint8_t>(1234), out.data(), vector);
      EXPECT_TRUE(std::equal(out.begin(), out.end(), ref.ptr<std::uint8_t>(1234))) << n << " pixels";
    }
  }
}

TEST(FastSlico, CompactConnectedLabelsOnSyntheticFrame) {
  fst::TempDir t;
  cv::Mat f = fst::demo_frames(t / "d", 1, 4)[0], big;
  cv::resize(f, big, cv::Size(256, 256));
  SuperpixelParams p;
  p.region_size = 16;
  Superpixels sp = compute_superpixels(big, p);
  EXPECT_GT(sp.count, 150);
  EXPECT_LT(sp.count, 400);
  double mn, mx;
  cv::minMaxLoc(sp.labels, &mn, &mx);
  EXPECT_EQ(mn, 0);
  EXPECT_EQ(mx, sp.count - 1);
  EXPECT_TRUE(connected(sp.labels, sp.count));
}

// The plain loop the assignment kernel must reproduce float for float (contraction off here too).
FS_NO_CONTRACT void naive_assign(const std::vector<std::uint8_t>& L, const std::vector<std::uint8_t>& A,
                                                            const std::vector<std::uint8_t>& B, int W, int ya, int yb, int S,
                                                            const std::vector<SlicCentre>& c, const std::vector<float>& inv_ml, float inv_s2,
                                                            std::vector<float>& dist, std::vector<std::int32_t>& label, std::vector<float>& dlab) {
  FS_NO_CONTRACT_BODY
  for (int k = 0; k < static_cast<int>(c.size()); ++k)
    for (int y = ya; y < yb; ++y)
      for (int x = 0; x < W; ++x) {
        const SlicCentre& ck = c[static_cast<std::size_t>(k)];
        if (y < static_cast<int>(ck.y) - S || y > static_cast<int>(ck.y) + S || x < static_cast<int>(ck.x) - S || x > static_cast<int>(ck.x) + S)
          continue;
        const std::size_t i = static_cast<std::size_t>(y) * W + x;
        const float dl = L[i] - ck.l, da = A[i] - ck.a, db = B[i] - ck.b;
        const float dc = dl * dl + da * da + db * db;
        const float dx = static_cast<float>(x) - ck.x, dy = static_cast<float>(y) - ck.y;
        const float d = dc * inv_ml[static_cast<std::size_t>(k)] + (dx * dx + dy * dy) * inv_s2;
        if (d < dist[i]) {
          dist[i] = d;
          label[i] = k;
          dlab[i] = dc;
        }
      }
}

TEST(FastSlico, AssignBandMatchesNaiveLoop) {
  std::mt19937 rng(7);
  const int W = 97, H = 61, S = 9, ya = 5, yb = 44;
  const std::size_t N = static_cast<std::size_t>(W) * H;
  std::vector<std::uint8_t> L(N + kSlicPad), A(N + kSlicPad), B(N + kSlicPad);
  for (std::size_t i = 0; i < N; ++i) {
    L[i] = static_cast<std::uint8_t>(rng() % 256);
    A[i] = static_cast<std::uint8_t>(rng() % 256);
    B[i] = static_cast<std::uint8_t>(rng() % 256);
  }
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::vector<SlicCentre> c;
  std::vector<float> inv_ml;
  for (int k = 0; k < 40; ++k) {  // windows clipped at every image edge and at the band's rows
    c.push_back({255 * u(rng), 255 * u(rng), 255 * u(rng), (W + 10) * u(rng) - 5, (H + 10) * u(rng) - 5});
    inv_ml.push_back(1.0f / (1 + 400 * u(rng)));
  }
  std::vector<float> dist0(N), dlab0(N, -1.0f);
  for (std::size_t i = 0; i < N; ++i) dist0[i] = i % 3 ? std::numeric_limits<float>::max() : 2 * u(rng);
  std::vector<std::int32_t> label0(N, -1);
  std::vector<float> dist_ref = dist0, dlab_ref = dlab0;
  std::vector<std::int32_t> label_ref = label0;
  const float inv_s2 = 1.0f / (S * S);
  naive_assign(L, A, B, W, ya, yb, S, c, inv_ml, inv_s2, dist_ref, label_ref, dlab_ref);
  std::size_t taken = 0;
  for (std::size_t i = 0; i < N; ++i) taken += label_ref[i] >= 0;
  const struct {
    SlicKernel kernel;
    const char* isa;
    bool has;
  } kernels[] = {
      {SlicKernel::best, "", true},
      {SlicKernel::plain, "", true},
#if defined(__x86_64__)
      {SlicKernel::avx2, "avx2", __builtin_cpu_supports("avx2") != 0},
      {SlicKernel::avx512, "avx512f", __builtin_cpu_supports("avx512f") != 0},
#endif
  };
  for (const auto& [kernel, isa, has] : kernels) {
    if (!has) {
      std::printf("[  SKIPPED ] the %s assignment kernel: this CPU lacks %s\n", isa, isa);
      continue;
    }
    std::vector<float> dist = dist0, dlab = dlab0;
    std::vector<std::int32_t> label = label0;
    assign_band(L.data(), A.data(), B.data(), W, ya, yb, S, c.data(), static_cast<int>(c.size()), inv_ml.data(), inv_s2, dist.data(), label.data(),
                dlab.data(), kernel);
    for (std::size_t i = 0; i < N; ++i) {
      ASSERT_EQ(label[i], label_ref[i]) << "kernel " << static_cast<int>(kernel) << ", pixel " << i;
      ASSERT_EQ(dist[i], dist_ref[i]) << "kernel " << static_cast<int>(kernel) << ", pixel " << i;
      ASSERT_EQ(dlab[i], dlab_ref[i]) << "kernel " << static_cast<int>(kernel) << ", pixel " << i;
    }
  }
  EXPECT_GT(taken, N / 3);  // the case exercises the update, not only the clipping
}

TEST(FastSlico, BoundaryQualityNoWorseThanOpenCVOnCamVid) {
  FS_REQUIRE_SHARED("data/camvid/CamVid/val");
  std::vector<std::string> files;
  for (const auto& e : fs::directory_iterator(shared_path)) files.push_back(e.path().string());
  std::sort(files.begin(), files.end());
  double br[2] = {0, 0}, ue[2] = {0, 0}, ms[2] = {0, 0};
  int n = 0;
  for (std::size_t i = 0; i < files.size(); i += files.size() / 8) {
    cv::Mat img = cv::imread(files[i]), work;
    cv::Mat gt8 = cv::imread(fs::path(files[i]).parent_path().parent_path().string() + "/valannot/" + fs::path(files[i]).filename().string(),
                             cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(gt8.empty());
    cv::resize(img, work, cv::Size(512, 512), 0, 0, cv::INTER_AREA);
    cv::Mat gt;
    cv::resize(gt8, gt8, cv::Size(512, 512), 0, 0, cv::INTER_NEAREST);
    gt8.convertTo(gt, CV_32S);
    for (int ours = 0; ours < 2; ++ours) {
      SuperpixelParams p;
      p.fast_slico = ours == 1;
      auto t0 = std::chrono::steady_clock::now();
      Superpixels sp = compute_superpixels(work, p);
      ms[ours] += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      br[ours] += boundary_recall(sp.labels, gt);
      ue[ours] += undersegmentation(sp.labels, gt, sp.count);
      if (ours) {
        EXPECT_TRUE(connected(sp.labels, sp.count));
      }
    }
    ++n;
  }
  std::printf("[slico] %d CamVid frames at 512^2: OpenCV BR %.4f UE %.4f %.1f ms | ours BR %.4f UE %.4f %.1f ms\n", n, br[0] / n,
              ue[0] / n, ms[0] / n, br[1] / n, ue[1] / n, ms[1] / n);
  EXPECT_GE(br[1] / n, br[0] / n - 0.01);
  EXPECT_LE(ue[1] / n, ue[0] / n + 0.005);
}

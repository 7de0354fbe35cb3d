// Our SLICO against OpenCV's on real frames: boundary recall and undersegmentation error with
// respect to the CamVid ground truth must be no worse (small tolerance), labels compact and
// connected.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <chrono>
#include <map>
#include <queue>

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

#include "demo/synthetic.hpp"

#include <cmath>
#include <filesystem>
#include <opencv2/imgproc.hpp>
#include <random>

#include "io/atomic_file.hpp"

namespace fs = std::filesystem;

namespace frontier_seg {

namespace {

enum Terrain { Sky = 0, Grass, Dirt, Gravel, Bush, Water, kTerrains };
const char* const kNames[] = {"sky", "grass", "dirt", "gravel", "bush", "water"};
const int kRgb[][3] = {{120, 170, 235}, {70, 140, 50}, {140, 100, 60}, {150, 150, 145}, {30, 80, 30}, {40, 80, 150}};

// Smooth noise in [0, 1]: uniform noise on a coarse grid, upsampled bicubically.
cv::Mat smooth_noise(std::mt19937_64& rng, cv::Size size, int cell) {
  cv::Mat small(std::max(2, size.height / cell + 2), std::max(2, size.width / cell + 2), CV_32F);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  for (int y = 0; y < small.rows; ++y)
    for (int x = 0; x < small.cols; ++x) small.at<float>(y, x) = u(rng);
  cv::Mat big;
  cv::resize(small, big, cv::Size(small.cols * cell, small.rows * cell), 0, 0, cv::INTER_CUBIC);
  return big(cv::Rect(0, 0, size.width, size.height)).clone();
}

}  // namespace

DemoVideo render_demo_video(const std::string& dir, int frames, int width, int height, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  DemoVideo v;
  v.frames = frames;
  v.frames_dir = (fs::path(dir) / "frames").string();
  v.gt_dir = (fs::path(dir) / "gt").string();
  v.colormap = (fs::path(dir) / "colormap.txt").string();
  ensure_writable_dir(v.frames_dir);
  ensure_writable_dir(v.gt_dir);
  std::string cm = "# Frontier-Seg demo terrain classes: id name R G B\n";
  for (int c = 0; c < kTerrains; ++c)
    cm += std::to_string(c) + " " + kNames[c] + " " + std::to_string(kRgb[c][0]) + " " + std::to_string(kRgb[c][1]) + " " +
          std::to_string(kRgb[c][2]) + "\n";
  write_text_atomic(v.colormap, cm);

  // The world is wider and taller than a frame; the camera pans right and bobs.
  const int W = width * 3, H = height + height / 3;
  const cv::Size ws(W, H);
  cv::Mat label(ws, CV_8U);
  cv::Mat regions = smooth_noise(rng, ws, 90), regions2 = smooth_noise(rng, ws, 60);
  cv::Mat horizon = smooth_noise(rng, cv::Size(W, 1), 120);
  for (int y = 0; y < H; ++y) {
    for (int x = 0; x < W; ++x) {
      const float hy = H * (0.30f + 0.12f * horizon.at<float>(0, x));
      Terrain t;
      if (y < hy) {
        t = Sky;
      } else {
        // A dirt track that widens towards the bottom (perspective-like), meandering sideways.
        const float depth = (y - hy) / (H - hy);
        const float r = regions.at<float>(y, x), r2 = regions2.at<float>(y, x);
        const float road_half = 0.04f + 0.10f * depth;
        const float road_c = 0.5f + 0.25f * std::sin(x * 2.0f * static_cast<float>(CV_PI) / (W * 0.7f));
        const float yn = static_cast<float>(y) / H;
        if (std::fabs(yn - (0.55f + 0.3f * (road_c - 0.5f)) - 0.2f * depth) < road_half * 0.6f && depth > 0.15f) t = Dirt;
        else if (r > 0.68f) t = Bush;
        else if (r < 0.22f && depth > 0.2f) t = Water;
        else if (r2 > 0.7f) t = Gravel;
        else t = Grass;
      }
      label.at<uchar>(y, x) = static_cast<uchar>(t);
    }
  }
  // Textures per terrain.
  cv::Mat fine = smooth_noise(rng, ws, 2), mid = smooth_noise(rng, ws, 6), coarse = smooth_noise(rng, ws, 25);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  cv::Mat world(ws, CV_8UC3);
  for (int y = 0; y < H; ++y) {
    for (int x = 0; x < W; ++x) {
      const int t = label.at<uchar>(y, x);
      const float f = fine.at<float>(y, x), m = mid.at<float>(y, x), c = coarse.at<float>(y, x);
      float k = 1.0f;
      switch (t) {
        case Sky: k = 0.9f + 0.25f * c - 0.15f * static_cast<float>(y) / H; break;                 // smooth gradient + clouds
        case Grass: k = 0.6f + 0.5f * f * (0.6f + 0.4f * std::sin(x * 0.9f)) + 0.2f * c; break;   // blades
        case Dirt: k = 0.75f + 0.3f * m + 0.1f * f; break;                                           // smooth
        case Gravel: k = 0.45f + 0.9f * (u(rng) * 0.5f + 0.5f * f); break;                           // speckle
        case Bush: k = 0.5f + 0.9f * m * m + 0.2f * f; break;                                        // blobs
        case Water: k = 0.8f + 0.35f * std::sin(y * 0.8f + 6 * m) * 0.5f + 0.1f * c; break;         // ripples
        default: break;
      }
      cv::Vec3b& p = world.at<cv::Vec3b>(y, x);
      for (int ch = 0; ch < 3; ++ch) p[2 - ch] = cv::saturate_cast<uchar>(kRgb[t][ch] * k);
    }
  }
  for (int i = 0; i < frames; ++i) {
    const double s = frames > 1 ? static_cast<double>(i) / (frames - 1) : 0.0;
    const int x0 = static_cast<int>(s * (W - width - 1));
    const int y0 = static_cast<int>((H - height) * (0.5 + 0.45 * std::sin(i * 0.35)));
    const cv::Rect roi(x0, std::clamp(y0, 0, H - height), width, height);
    char name[32];
    std::snprintf(name, sizeof name, "%04d.png", i);
    write_image_atomic((fs::path(v.frames_dir) / name).string(), world(roi));
    write_image_atomic((fs::path(v.gt_dir) / name).string(), label(roi));
  }
  return v;
}

}  // namespace frontier_seg

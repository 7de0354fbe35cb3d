#pragma once
// Helpers shared by the tests: temporary folders, the shared data location, random data.
#include <cstdlib>

#include <opencv2/core.hpp>

#include "frontier_seg/params.hpp"
#include <filesystem>
#include <random>
#include <string>
#include <vector>

namespace fst {

/// A fresh folder under the system temp dir, removed at scope exit.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  const std::string& path() const { return path_; }
  std::string operator/(const std::string& rel) const { return path_ + "/" + rel; }

 private:
  std::string path_;
};

/// A fresh folder (alive for the whole test binary) filled by `command`, a shell command in which
/// "{OUT}" stands for the folder; a failing command is a test failure naming `what`.
std::string write_fixtures(const std::string& command, const std::string& what);

/// ../shared next to the repository (or $FRONTIER_SEG_SHARED); "" when absent.
std::string shared_dir();

std::vector<float> random_floats(std::size_t n, unsigned seed, float lo = -1.f, float hi = 1.f);

/// Normalised mean squared error sum((a-b)^2) / sum(b^2).
double nmse(const float* a, const float* b, std::size_t n);

/// Small, fast pipeline settings for tests: 128^2 frames, region 16, 2 threads.
frontier_seg::PipelineParams small_params(int window, int k_local, int k_global);

/// `n` frames (160x120 BGR) of the synthetic demo video rendered under `dir`.
std::vector<cv::Mat> demo_frames(const std::string& dir, int n, unsigned seed);

}  // namespace fst

#define FS_REQUIRE_SHARED(rel)                                                                     \
  const std::string shared_path = fst::shared_dir().empty() ? "" : fst::shared_dir() + "/" + rel; \
  if (shared_path.empty() || !std::filesystem::exists(shared_path))                                \
  GTEST_SKIP() << "skipped: shared data " << rel << " not found (expected ../shared next to the repository)"

#include <gtest/gtest.h>
#include <unistd.h>

#include <deque>

#include <opencv2/imgcodecs.hpp>

#include "demo/synthetic.hpp"
#include "test_util.hpp"

namespace fs = std::filesystem;

namespace fst {

TempDir::TempDir() {
  std::string tmpl = (fs::temp_directory_path() / "fstest-XXXXXX").string();
  std::vector<char> buf(tmpl.begin(), tmpl.end());
  buf.push_back('\0');
  char* p = ::mkdtemp(buf.data());
  if (!p) throw std::runtime_error("mkdtemp failed");
  path_ = p;
}
TempDir::~TempDir() {
  std::error_code ec;
  fs::remove_all(path_, ec);
}

std::string write_fixtures(const std::string& command, const std::string& what) {
  static std::deque<TempDir> dirs;  // each call's folder lives until the binary exits
  const std::string out = dirs.emplace_back() / "fx";
  std::string cmd = command;
  for (std::size_t at; (at = cmd.find("{OUT}")) != std::string::npos;) cmd.replace(at, 5, "'" + out + "'");
  if (std::system(cmd.c_str()) != 0) ADD_FAILURE() << "writing the " << what << " fixtures failed: " << cmd;
  return out;
}

std::string shared_dir() {
  if (const char* e = std::getenv("FRONTIER_SEG_SHARED")) return e;
  fs::path p = fs::path(FS_SOURCE_DIR).parent_path() / "shared";
  std::error_code ec;
  return fs::is_directory(p, ec) ? p.string() : "";
}

std::vector<float> random_floats(std::size_t n, unsigned seed, float lo, float hi) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(lo, hi);
  std::vector<float> v(n);
  for (auto& x : v) x = u(rng);
  return v;
}

double nmse(const float* a, const float* b, std::size_t n) {
  double num = 0, den = 0;
  for (std::size_t i = 0; i < n; ++i) {
    num += (static_cast<double>(a[i]) - b[i]) * (static_cast<double>(a[i]) - b[i]);
    den += static_cast<double>(b[i]) * b[i];
  }
  return den > 0 ? num / den : num;
}

frontier_seg::PipelineParams small_params(int window, int k_local, int k_global) {
  frontier_seg::PipelineParams p;
  p.superpixels.size = 128;
  p.superpixels.region_size = 16;
  p.window = window;
  p.k_local = k_local;
  p.k_global = k_global;
  p.n_init = 2;
  p.threads = 2;
  return p;
}

std::vector<cv::Mat> demo_frames(const std::string& dir, int n, unsigned seed) {
  frontier_seg::DemoVideo v = frontier_seg::render_demo_video(dir, n, 160, 120, seed);
  std::vector<cv::Mat> out;
  for (int i = 0; i < n; ++i) {
    char name[16];
    std::snprintf(name, sizeof name, "/%04d.png", i);
    out.push_back(cv::imread(v.frames_dir + name));
  }
  return out;
}

}  // namespace fst

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}

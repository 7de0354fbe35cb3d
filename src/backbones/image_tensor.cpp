#include "backbones/image_tensor.hpp"

#include <filesystem>
#include <opencv2/imgproc.hpp>

#include "frontier_seg/error.hpp"
#include "io/image_convert.hpp"

namespace fs = std::filesystem;

namespace frontier_seg {

std::string resolve_weights_path(const std::string& path, const std::string& backbone, const std::string& hint) {
  std::error_code ec;
  if (path.empty()) throw Error(ErrorKind::Weights, "", backbone + " needs --weights: " + hint);
  if (fs::is_directory(path, ec)) {
    const fs::path f = fs::path(path) / "model.safetensors";
    if (fs::is_regular_file(f, ec)) return f.string();
    throw Error(ErrorKind::Weights, path, "folder holds no model.safetensors; " + hint);
  }
  if (!fs::exists(path, ec)) throw Error(ErrorKind::Weights, path, "weights file does not exist; " + hint);
  return path;
}

std::vector<float> image_to_chw(const ImageView& view, const float mean[3], const float stdev[3]) {
  cv::Mat bgr = to_bgr_mat(view);
  const int H = bgr.rows, W = bgr.cols;
  const std::size_t plane = static_cast<std::size_t>(H) * W;
  std::vector<float> out(3 * plane);
  for (int y = 0; y < H; ++y) {
    const cv::Vec3b* r = bgr.ptr<cv::Vec3b>(y);
    for (int x = 0; x < W; ++x)
      for (int c = 0; c < 3; ++c)  // c: R, G, B
        out[static_cast<std::size_t>(c) * plane + static_cast<std::size_t>(y) * W + x] =
            (static_cast<float>(r[x][2 - c]) / 255.0f - mean[c]) / stdev[c];
  }
  return out;
}

}  // namespace frontier_seg

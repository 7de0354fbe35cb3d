#include "backbones/image_tensor.hpp"

#include <filesystem>

#include "frontier_seg/error.hpp"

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
  if (view.width <= 0 || view.height <= 0 || view.data == nullptr) throw Error(ErrorKind::InvalidArgument, "", "empty image");
  if (view.stride < static_cast<std::size_t>(view.width * view.channels()))
    throw Error(ErrorKind::InvalidArgument, "", "image stride smaller than width * channels");
  // A table per channel of the 256 values, each the same float expression as computed per pixel
  // before (the same bits), read straight from the caller's pixels: a 512^2 frame 1.3 -> 0.3 ms,
  // which the backbone's thread, the pipeline's critical path, no longer spends.
  float lut[3][256];
  for (int c = 0; c < 3; ++c)
    for (int v = 0; v < 256; ++v) lut[c][v] = (static_cast<float>(v) / 255.0f - mean[c]) / stdev[c];
  const int H = view.height, W = view.width;
  const std::size_t plane = static_cast<std::size_t>(H) * W;
  std::vector<float> out(3 * plane);
  float* R = out.data();
  float* G = R + plane;
  float* B = G + plane;
  // Byte offsets of R, G and B within a pixel (all 0 for gray) and the pixel's size.
  const bool gray = view.format == PixelFormat::GRAY8, bgr = view.format == PixelFormat::BGR8;
  const std::size_t step = gray ? 1 : 3, ri = bgr ? 2 : 0, gi = gray ? 0 : 1, bi = bgr || gray ? 0 : 2;
  for (int y = 0; y < H; ++y) {
    const std::uint8_t* p = view.data + static_cast<std::size_t>(y) * view.stride;
    const std::size_t o = static_cast<std::size_t>(y) * W;
    for (int x = 0; x < W; ++x, p += step) {
      R[o + x] = lut[0][p[ri]];
      G[o + x] = lut[1][p[gi]];
      B[o + x] = lut[2][p[bi]];
    }
  }
  return out;
}

}  // namespace frontier_seg

#pragma once
// A synthetic off-road-like video with ground truth, so `frontier-seg demo` needs no files.
#include <cstdint>
#include <string>
#include <vector>

namespace frontier_seg {

struct DemoVideo {
  std::string frames_dir;   ///< NNNN.png frames
  std::string gt_dir;       ///< NNNN.png 8-bit class ids
  std::string colormap;     ///< "id name R G B" file of the classes
  int frames = 0;
};

/// Renders `frames` frames of width x height: a camera panning and bobbing over a wide world of
/// textured terrain (sky, grass, dirt track, gravel, bushes, water). Writes atomically into `dir`.
DemoVideo render_demo_video(const std::string& dir, int frames, int width, int height, std::uint64_t seed);

}  // namespace frontier_seg

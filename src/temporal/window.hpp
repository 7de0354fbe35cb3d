#pragma once
// The map/reduce boundary: everything the global stage needs from one window, serialisable, so
// windows can be cached (resume), streamed, or computed on other machines.
#include <cstdint>
#include <string>
#include <vector>

namespace frontier_seg {

/// One frame's part of a window result. Superpixel label maps live in the cache folder.
struct FrameRecord {
  std::uint64_t index = 0;
  std::string input, name;
  int width = 0, height = 0;              ///< original resolution
  std::vector<std::uint32_t> sp_pixels;   ///< pixels per superpixel (working resolution)
  std::vector<std::int32_t> sp_segment;   ///< superpixel -> merged segment, frame-local
  int n_segments = 0;
};

/// Result of one window: its frames and the descriptors of their merged segments (frame by frame,
/// segment by segment).
struct WindowResult {
  int window = 0;
  int dim = 0;
  int local_k = 0;
  std::vector<FrameRecord> frames;
  std::vector<float> descriptors;          ///< n_segments_total x dim
  std::vector<std::uint32_t> seg_pixels;   ///< n_segments_total
  /// Per-frame mode: each segment's final cluster (empty in temporal mode, where the global stage
  /// assigns them).
  std::vector<std::int32_t> seg_label;
  std::size_t segments() const { return seg_pixels.size(); }
};

/// One frame's per-frame stage, before its window's local clustering: what a rank that computed a
/// frame of another rank's window hands to that rank.
struct FrameFeatures {
  FrameRecord rec;                    ///< sp_segment and n_segments not yet set
  int dim = 0;
  std::vector<float> pooled;          ///< sp_pixels.size() x dim raw pooled rows
  std::vector<float> cls, registers;  ///< the backbone's global tokens (may be empty)
};

std::string serialize(const WindowResult& w);
std::string serialize(const FrameFeatures& f);
/// Throws Error(Input) naming `path` when the bytes are not a valid frame.
FrameFeatures deserialize_frame(const std::string& bytes, const std::string& path);
/// Throws Error(Input) naming `path` when the bytes are not a valid window result.
WindowResult deserialize_window(const std::string& bytes, const std::string& path);

}  // namespace frontier_seg

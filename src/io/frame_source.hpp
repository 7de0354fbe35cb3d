#pragma once
// Lazy frame sources: a folder of images, a list file or a video. Nothing holds more than the
// frame being decoded.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace frontier_seg {

struct FrameRef {
  std::size_t index = 0;   ///< position in the (strided) sequence
  std::string input;       ///< path as read; "video.mp4#123" for the 123rd decoded video frame
  std::string name;        ///< unique output stem
  // Bags only (message_index < 0 elsewhere):
  std::int64_t stamp_ns = -1;       ///< header stamp, else the log time
  std::int64_t log_time_ns = -1;    ///< the bag's log time
  std::int64_t message_index = -1;  ///< position among the topic's messages (before the stride)
  std::string topic, frame_id;
};

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  /// Decodes the next frame (BGR8). Returns false at the end. A frame that does not decode throws
  /// Error(Input) naming it, after which next() continues with the following frame.
  virtual bool next(cv::Mat& bgr, FrameRef& ref) = 0;
  /// Advances past the next frame without decoding it (resume); false at the end.
  virtual bool skip(FrameRef& ref) = 0;
  /// Frame rate of a video source (after the stride), else 0.
  virtual double fps() const { return 0; }
  /// Number of frames if known up front, else 0 (a video's may be estimated from its duration).
  virtual std::size_t size_hint() const = 0;
  /// The exact number of frames, 0 where the source cannot know it. A video counts its packets
  /// (one pass over the file without decoding); elsewhere size_hint() is exact. Before reading.
  virtual std::size_t exact_size() { return size_hint(); }
  /// Moves to frame i (the next next() returns it) where the source allows: folders and lists at
  /// no cost, bags with an index by passing whole chunks by their message counts, videos by their
  /// packet index (decoding from the keyframe before i; VideoFileSource); false, and nothing
  /// moved, elsewhere (bags without an index, cameras).
  virtual bool seek(std::size_t) { return false; }
  /// Opens a folder, list file (.txt/.lst/.list), single image, video, or bag (ROS 1 .bag,
  /// .mcap, .db3, rosbag2 folder; `topic` picks the image topic). Throws Error(Input).
  static std::unique_ptr<FrameSource> open(const std::string& input, int stride = 1, const std::string& topic = "");
};

/// True when a < b in natural order ("f2" < "f10").
bool natural_less(const std::string& a, const std::string& b);
/// Unique output stems for paths: the file stem, or, where stems collide, the path relative to
/// the deepest common folder with separators turned into '_'.
std::vector<std::string> unique_names(const std::vector<std::string>& paths);
bool is_image_path(const std::string& path);
/// Paths named by a list file's text (one per line, '#' comments, blank lines skipped, relative
/// paths resolved against the list file's folder). Throws Error(Input) naming `path`.
std::vector<std::string> parse_list_file(const std::string& text, const std::string& path);

}  // namespace frontier_seg

#pragma once
// Video files decoded with FFmpeg's own libraries (libavformat, libavcodec, libswscale) instead of
// cv::VideoCapture, for one reason: a frame-exact seek. OpenCV's CAP_PROP_POS_FRAMES turns the frame
// number into a time from the nominal frame rate, so it lands on the wrong frame where timestamps
// are irregular (variable rate, dropped frames), and a rank that lands one frame off would label
// other frames than one process does. Here opening reads the container's packets once without
// decoding them (a demux-only index: every frame's timestamp, the keyframes); seek(i) jumps to the
// last keyframe at or before frame i's timestamp, decodes forward to exactly that timestamp and
// checks it got there. Frames are numbered by the index in every reader, so a packet that decodes
// to no frame (a damaged file) leaves a gap, reported as a frame that does not decode (Error
// naming "video#N"; --skip-bad passes it), instead of shifting the numbers after it in one reader
// and not in another. Where a file's timestamps do not allow an index (missing, repeated, a stream
// that does not open on a keyframe, frames decoded with other timestamps than their packets')
// frames are counted as they decode and seek decodes from the start. Either way frame i is the frame reading in order reaches, pixel for pixel. The decoder
// runs FFmpeg's automatic thread count (all cores, frame and slice threads).
#include <cstddef>
#include <memory>
#include <string>

#include "io/frame_source.hpp"

namespace frontier_seg {

class VideoFileSource : public FrameSource {
 public:
  /// Throws Error(Input) naming `path` when it holds no video stream FFmpeg can decode.
  VideoFileSource(const std::string& path, int stride);
  ~VideoFileSource() override;
  bool next(cv::Mat& bgr, FrameRef& ref) override;
  bool skip(FrameRef& ref) override;
  double fps() const override;
  std::size_t size_hint() const override { return hint_; }
  std::size_t exact_size() override;
  /// Frame i (after the stride) is what the next next() returns; false only past the last frame.
  bool seek(std::size_t i) override;
  /// Frames the decoder has produced since the file was opened (seeking included): what a seek
  /// cost, for tests and the bench.
  std::size_t frames_decoded() const { return frames_decoded_; }
  /// Whether the packet index numbers the frames and seek() jumps by it.
  bool indexed() const;

 private:
  struct Decoder;
  struct Index;
  bool receive();                  // the decoder's next frame (into its AVFrame); false at the end
  bool take(std::size_t& raw);     // the next frame to hand out and its number (unstrided)
  void hold(std::size_t raw);      // the decoded frame is handed out by the next take()
  bool advance(std::size_t raw);   // decodes forward until the next frame is frame `raw`
  bool jump(std::size_t raw);      // seek() in unstrided frame numbers
  void fill(FrameRef& ref, std::size_t raw);
  void reopen();

  std::string path_, stem_;
  int stride_;
  double fps_ = 0;
  std::size_t hint_ = 0;
  std::unique_ptr<Decoder> dec_;
  std::unique_ptr<Index> index_;
  std::size_t raw_ = 0;            // unstrided number of the next frame to hand out
  bool held_ = false;              // the decoder's current frame is still to be handed out ...
  std::size_t held_raw_ = 0;       // ... as this number (> raw_ where frames in between did not decode)
  std::size_t frames_decoded_ = 0;
};

}  // namespace frontier_seg

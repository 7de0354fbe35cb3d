#pragma once
// Video files decoded with FFmpeg's own libraries (libavformat, libavcodec, libswscale) instead of
// cv::VideoCapture, for one reason: a frame-exact seek. OpenCV's CAP_PROP_POS_FRAMES turns the frame
// number into a time from the nominal frame rate, so it lands on the wrong frame where timestamps
// are irregular (variable rate, dropped frames), and a rank that lands one frame off would label
// other frames than one process does. Here seek(i) reads the container's packets once without
// decoding them (a demux-only index of every frame's timestamp and the keyframes), jumps to the
// last keyframe at or before frame i's timestamp, decodes forward to exactly that timestamp and
// checks it got there; where a file's timestamps do not allow that (missing, repeated, a stream
// that does not start on a keyframe) it decodes from the start instead. Either way frame i is the
// frame reading in order reaches, pixel for pixel — given that every packet decodes to one frame:
// in a damaged file whose packet fails to decode, reading in order numbers the frames after it
// one lower than the index does (the MPI ranks' frame numbers then differ from one process's).
// The decoder runs FFmpeg's automatic thread count (all cores, frame and slice threads).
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
  /// Whether seek() can jump by the packet index (known after the first seek that needed it).
  bool indexed() const;

 private:
  struct Decoder;
  struct Index;
  bool receive();               // the next decoded frame into the decoder's frame; false at the end
  bool advance(std::size_t raw);  // decodes forward until the next frame is frame `raw` (unstrided)
  bool jump(std::size_t raw);     // seek() in unstrided frame numbers
  void fill(FrameRef& ref, std::size_t raw);
  void reopen();
  const Index& index();

  std::string path_, stem_;
  int stride_;
  double fps_ = 0;
  std::size_t hint_ = 0;
  std::unique_ptr<Decoder> dec_;
  std::unique_ptr<Index> index_;
  std::size_t raw_ = 0;         // unstrided number of the frame the decoder gives next
  std::size_t frames_decoded_ = 0;
};

}  // namespace frontier_seg

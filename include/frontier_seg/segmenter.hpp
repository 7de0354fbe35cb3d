#pragma once
/// @file segmenter.hpp
/// The offline temporal segmenter (paper steps 1-5) and the whole `segment` job.
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "frontier_seg/backbone.hpp"
#include "frontier_seg/image.hpp"
#include "frontier_seg/params.hpp"

namespace frontier_seg {

enum class LogLevel { Debug, Info, Warning };
class Comm;  // the ranks of a distributed run (internal: src/temporal/comm.hpp)

/// The library never prints: it reports through these. All are optional and are called from the
/// thread that called into the library.
struct Callbacks {
  std::function<void(LogLevel, const std::string&)> log;
  /// stage ("frames", "global", "paint"), units done, units total (0 when unknown)
  std::function<void(const std::string& stage, std::size_t done, std::size_t total)> progress;
  /// Polled at safe points; returning true stops with Error(Interrupted).
  std::function<bool()> should_abort;
};

/// Seconds spent per stage, summed over the run.
struct StageTimes {
  double decode = 0, superpixels = 0, features = 0, pooling = 0, local_clustering = 0,
         global_clustering = 0, paint = 0;
};

/// Offline segmenter: add frames in order, call finish(), then read each frame's labels.
/// Memory: per-window state plus merged descriptors; superpixel maps are spilled to cache_dir.
/// Thread safety: not thread-safe; uses params.threads internally.
class Segmenter {
 public:
  /// `cache_dir` is created if needed and holds superpixel maps and per-window results.
  Segmenter(const PipelineParams& params, Backbone& backbone, const std::string& cache_dir,
            Callbacks callbacks = {});
  ~Segmenter();
  Segmenter(const Segmenter&) = delete;
  Segmenter& operator=(const Segmenter&) = delete;

  /// Adds the next frame (any size; it is resized to params.superpixels.size).
  void add_frame(const ImageView& image);
  /// Same, recording where the frame came from (kept in the window results for resume).
  void add_frame(const ImageView& image, const std::string& input, const std::string& name);
  /// Loads the cached result of window `w` (OUTDIR/cache/windows) instead of computing it again.
  /// Only before any add_frame() of a later window; returns the inputs of its frames, or an empty
  /// list when no valid cache file for that window exists. Each entry: (input, name).
  std::vector<std::pair<std::string, std::string>> resume_window(int w);
  /// Runs the last window and the global stage. Call once after the last add_frame().
  void finish();
  /// Frames added so far.
  std::size_t frames() const;
  /// Global cluster ids of frame i at its original resolution (after finish()). Safe to call
  /// for different frames from several threads at once.
  LabelMap labels(std::size_t i) const;
  /// What labels(i) paints frame i from (after finish()): its index, original size and
  /// superpixel -> global cluster table. Sharded runs hand it to another rank, whose
  /// labels_from() paints the frame from the superpixel map in the shared cache, so that every
  /// rank paints an equal share of the frames whichever windows it owns.
  struct PaintTable {
    std::uint64_t index = 0;
    int width = 0, height = 0;
    std::vector<std::uint16_t> lut;
  };
  PaintTable paint_table(std::size_t i) const;
  /// labels(i) from paint_table(i), of this Segmenter or of another one on the same cache folder.
  LabelMap labels_from(const PaintTable& table) const;
  /// Global clusters in use (after finish()).
  int clusters() const;
  /// Pixels (at working resolution) per global cluster (after finish()).
  std::vector<std::uint64_t> cluster_sizes() const;
  const StageTimes& times() const;
  /// Sharded runs (one segmenter per MPI rank): this one holds the windows from `first_window`
  /// on, starting at frame `first_frame`, and its global stage reduces over `comm`. Call before
  /// the first add_frame() / resume_window(); frames() and labels() then count from first_frame.
  void distribute(Comm& comm, int first_window, std::size_t first_frame);
  /// Sharded runs split the per-frame work by frames, not windows: a rank computes frame `index`
  /// of a window another rank owns — superpixels (spilled to the shared cache), features, pooled
  /// rows — and hands the returned bytes to that rank's add_computed_frame(). Adds nothing here.
  std::string compute_frame(const ImageView& image, std::uint64_t index, const std::string& input, const std::string& name);
  /// Adds a frame computed by compute_frame() as the next frame; `where` names the bytes' source
  /// in errors (a corrupt or out-of-order frame throws Error(Input)).
  void add_computed_frame(const std::string& bytes, const std::string& where);
  /// Bytes this rank sent per global k-means iteration (after finish()).
  std::uint64_t global_bytes_per_iteration() const;

 private:
  friend class OnlineSegmenter;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Options of the whole `frontier-seg segment` job.
struct SegmentJob {
  std::string input;           ///< video file, folder of frames, list file, or bag (.bag, .mcap, .db3, rosbag2 folder)
  std::string topic;           ///< bags: the image topic (empty: the only one)
  /// Also write the labels and overlays as an MCAP bag (/frontier_seg/labels, /frontier_seg/overlay).
  std::string output_bag;
  std::string outdir;
  BackboneOptions backbone;
  PipelineParams params;
  int stride = 1;              ///< keep every stride-th frame of the input
  bool overlay = false;        ///< also write overlay/<name>.jpg
  bool skip_bad = false;       ///< skip undecodable frames instead of failing (recorded in run.json)
  bool keep_cache = false;     ///< keep OUTDIR/cache (superpixel maps, window results) after success
  /// Continue an interrupted run: finished windows cached in OUTDIR/cache are loaded instead of
  /// recomputed. The cache must come from a run with the same input and parameters.
  bool resume = false;
  /// Streaming mode (OnlineSegmenter): labels are final 1 + online_params.commit_delay windows
  /// after a frame arrives.
  bool online = false;
  OnlineParams online_params;
  /// Called for every frame whose labels were just written (index, seconds since the frame was read).
  std::function<void(std::size_t, double)> on_frame_written;
  std::string command_line;    ///< recorded in run.json
  std::string video;           ///< also write the overlay as a video (mp4v) here
  bool side_by_side = false;   ///< video frames show input | overlay
  double fps = 0;              ///< video frame rate; 0 = the input video's, else 10
};

struct SegmentSummary {
  std::size_t frames = 0;
  std::size_t resumed_windows = 0;  ///< windows loaded from the cache (resume)
  std::vector<std::string> skipped;  ///< inputs that could not be decoded (with skip_bad)
  int clusters = 0;
  double seconds = 0;
};

/// Runs the job end to end: reads frames lazily, segments, writes OUTDIR/labels/*.png (16-bit,
/// original resolution), optional overlays and run.json, every file written atomically.
SegmentSummary run_segment(const SegmentJob& job, const Callbacks& callbacks = {});

}  // namespace frontier_seg

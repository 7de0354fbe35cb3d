// The whole `segment` job: frame source -> Segmenter -> label PNGs, overlays and run.json.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <future>
#include <climits>
#include <cstdlib>
#include <fstream>
#include <thread>
#include <atomic>
#include <exception>
#include <mutex>
#include <system_error>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <map>
#include <cstring>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>  // the IMWRITE_ constants only
#include <opencv2/imgproc.hpp>

#include "common/memory.hpp"
#include "common/stage_worker.hpp"
#include "common/threads.hpp"
#include "frontier_seg/error.hpp"
#include "frontier_seg/online.hpp"
#include "frontier_seg/segmenter.hpp"
#include "io/atomic_file.hpp"
#include "io/bag/bag_reader.hpp"
#include "io/bag/label_bag.hpp"
#include "io/frame_source.hpp"
#include "io/image_convert.hpp"
#include "io/label_io.hpp"
#include "io/opencv_module.hpp"
#include "io/run_json.hpp"
#include "temporal/comm.hpp"
#include "temporal/shard.hpp"
#include "temporal/steal.hpp"
#include "viz/palette.hpp"

namespace fs = std::filesystem;

namespace frontier_seg {

namespace {

using Clock = std::chrono::steady_clock;

// Decodes the next good frame; bad frames are skipped (and reported once) when skip_bad is set.
bool next_frame(FrameSource& src, cv::Mat& bgr, FrameRef& ref, bool skip_bad, std::vector<std::string>* skipped,
                const Callbacks& cb) {
  for (;;) {
    try {
      return src.next(bgr, ref);
    } catch (const Error& e) {
      if (!skip_bad || e.kind() != ErrorKind::Input) throw;
      if (skipped) {
        skipped->push_back(e.file());
        if (cb.log) cb.log(LogLevel::Warning, std::string("skipping ") + e.what());
      }
    }
  }
}

// Decodes frame i+1 on a helper thread while the caller works on frame i: file decoding (PNG,
// JPEG, video) then overlaps the pipeline instead of adding to it. Errors surface in next(), in
// frame order, as without the lookahead.
class Prefetcher {
 public:
  /// Reads at most `limit` frames (a rank's share of the input).
  Prefetcher(FrameSource& src, bool skip_bad, std::size_t limit = SIZE_MAX) : src_(src), skip_bad_(skip_bad), left_(limit) { start(); }
  /// The next good frame, as next_frame(); new entries of `skipped` are logged here (the caller's
  /// thread), not by the helper.
  bool next(cv::Mat& bgr, FrameRef& ref, std::vector<std::string>& skipped, const Callbacks& cb) {
    worker_.wait();  // rethrows the decode error of this frame
    skipped.insert(skipped.end(), skipped_.begin(), skipped_.end());
    skipped_.clear();
    for (const std::string& m : messages_)
      if (cb.log) cb.log(LogLevel::Warning, m);
    messages_.clear();
    if (!ok_) return false;
    std::swap(bgr, bgr_);
    ref = ref_;
    start();
    return true;
  }

 private:
  void start() {
    if (left_ == 0) {
      ok_ = false;
      return;
    }
    --left_;
    worker_.submit([this] {
      Callbacks collect;
      collect.log = [this](LogLevel, const std::string& m) { messages_.push_back(m); };
      ok_ = next_frame(src_, bgr_, ref_, skip_bad_, &skipped_, collect);
    });
  }
  FrameSource& src_;
  bool skip_bad_;
  std::size_t left_;
  cv::Mat bgr_;
  FrameRef ref_;
  bool ok_ = false;
  std::vector<std::string> skipped_, messages_;
  StageWorker worker_;  // last: stops (and waits for its job) before the members the job uses go
};

// Writes each frame's outputs: the label PNG, the optional overlay JPEG and the optional video.
class OutputWriter {
 public:
  OutputWriter(const SegmentJob& job, double source_fps) : job_(job), fps_(job.fps > 0 ? job.fps : (source_fps > 0 ? source_fps : 10.0)) {
    if (!job.output_bag.empty()) bag_ = std::make_unique<bag::LabelBagWriter>(job.output_bag);
  }
  ~OutputWriter() {
    if (writer_) {
      cv_->writer_close(writer_);
      std::error_code ec;
      fs::remove(tmp_video_, ec);  // not closed: an error happened, leave nothing half-written
    }
  }
  bool needs_images() const { return job_.overlay || !job_.video.empty() || bag_; }
  nlohmann::json write(const FrameRef& ref, LabelMap& lm, const cv::Mat* img) {
    cv::Mat lab(lm.height, lm.width, CV_16U, lm.labels.data());
    const std::string rel = "labels/" + ref.name + ".png";
    write_label_png((fs::path(job_.outdir) / rel).string(), lab);
    nlohmann::json fj = {{"index", ref.index}, {"input", ref.input}, {"labels", rel}};
    // Frames from files get stamps from their index and the frame rate.
    const std::int64_t stamp = ref.stamp_ns >= 0 ? ref.stamp_ns : static_cast<std::int64_t>(std::llround(ref.index * 1e9 / fps_));
    fj["stamp_ns"] = stamp;
    if (ref.message_index >= 0) {
      fj["topic"] = ref.topic;
      fj["message_index"] = ref.message_index;
      fj["frame_id"] = ref.frame_id;
    }
    cv::Mat ov;
    if (img && img->size() == lab.size() && (job_.overlay || !job_.video.empty() || bag_)) ov = overlay(*img, lab);
    if (bag_) bag_->add(stamp, static_cast<std::uint64_t>(ref.log_time_ns >= 0 ? ref.log_time_ns : stamp), ref.frame_id, lab, ov);
    if (!ov.empty()) {
      if (job_.overlay) {
        const std::string orel = "overlay/" + ref.name + ".jpg";
        write_image_atomic((fs::path(job_.outdir) / orel).string(), ov, {cv::IMWRITE_JPEG_QUALITY, 90});
        fj["overlay"] = orel;
      }
      if (!job_.video.empty()) add_video_frame(*img, ov);
    }
    return fj;
  }
  void close() {
    if (bag_) bag_->close();
    if (!writer_) return;
    cv_->writer_close(writer_);
    writer_ = nullptr;
    if (std::rename(tmp_video_.c_str(), job_.video.c_str()) != 0)
      throw Error(ErrorKind::Output, job_.video, "cannot move the finished video into place");
  }

 private:
  void add_video_frame(const cv::Mat& img, const cv::Mat& ov) {
    cv::Mat frame = ov;
    if (job_.side_by_side) cv::hconcat(img, ov, frame);
    if (!writer_) {
      size_ = frame.size();
      const fs::path v(job_.video);
      tmp_video_ = (v.parent_path() / (v.stem().string() + ".tmp." + std::to_string(::getpid()) + v.extension().string())).string();
      cv_ = &opencv_module("writing an .mp4 video");
      writer_ = cv_->writer_open(tmp_video_, fps_, size_.width, size_.height);
      if (!writer_) throw Error(ErrorKind::Output, job_.video, "cannot open a video writer (OpenCV/FFmpeg, mp4v)");
    }
    if (frame.size() != size_) cv::resize(frame, frame, size_);
    cv_->writer_write(writer_, frame);
  }
  const SegmentJob& job_;
  double fps_;
  std::unique_ptr<bag::LabelBagWriter> bag_;
  const OpenCvModule* cv_ = nullptr;  // loaded with the first video frame
  void* writer_ = nullptr;
  cv::Size size_;
  std::string tmp_video_;
};

// A rank's share of the input. The per-frame work (decoding, superpixels, features, pooling: two
// thirds of a MobileNetV2 run, more with DINOv2) is split by frames, in blocks of equal cost
// (temporal/shard); a window belongs to the rank that holds its first frame. So a rank's block starts with the last frames of the previous rank's last window
// ("foreign": computed first and handed over through the shared cache, so its owner never waits
// long) and its own last window ends in the next rank's block (read from there). Splitting by
// windows instead capped 160 frames at the default window of 100 on 2 ranks at 1.6x (100 + 60).
// The last rank reads to the end (a frame count can be an estimate: exact_size()).
std::size_t shard_window(const SegmentJob& job) { return job.params.per_frame ? 1 : static_cast<std::size_t>(job.params.window); }
double shard_share(const SegmentJob& job) { return job.params.per_frame ? 0.0 : local_clustering_share(job.backbone.name); }
Shard shard_of(std::size_t total, const SegmentJob& job, int rank, int ranks) {
  if (ranks == 1) return Shard{};
  if (total == 0)
    throw Error(ErrorKind::InvalidArgument, job.input,
                "the input's length is not known up front (a camera or a stream), so it cannot be split over ranks; run one rank");
  return make_shard(total, shard_window(job), rank, ranks, shard_share(job));
}

// The shared cache's hand-over of frames computed for another rank's window: FRAME.bin (the
// frame's features), FRAME.json (where it came from) and end.RANK (how many the rank made, written
// when it has made them all; a block can hold fewer frames than the size hint said).
std::string handover_path(const std::string& cache_dir, const std::string& leaf) { return cache_dir + "/frames/" + leaf; }

nlohmann::json ref_to_json(const FrameRef& r) {
  return {{"input", r.input}, {"name", r.name}, {"stamp_ns", r.stamp_ns}, {"log_time_ns", r.log_time_ns},
          {"message_index", r.message_index}, {"topic", r.topic}, {"frame_id", r.frame_id}};
}
FrameRef ref_from_json(const std::string& text, const std::string& path) {
  const nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object()) throw Error(ErrorKind::Input, path, "corrupt frame hand-over record (not a JSON object)");
  try {
    FrameRef r;
    r.input = j.at("input").get<std::string>();
    r.name = j.at("name").get<std::string>();
    r.stamp_ns = j.at("stamp_ns").get<std::int64_t>();
    r.log_time_ns = j.at("log_time_ns").get<std::int64_t>();
    r.message_index = j.at("message_index").get<std::int64_t>();
    r.topic = j.at("topic").get<std::string>();
    r.frame_id = j.at("frame_id").get<std::string>();
    return r;
  } catch (const nlohmann::json::exception& e) {
    throw Error(ErrorKind::Input, path, std::string("corrupt frame hand-over record (") + e.what() + ")");
  }
}

// out.mp4 -> out.rank2.mp4: with several ranks each writes the video and bag of its own frames.
std::string per_rank(const std::string& path, int rank, int ranks) {
  if (path.empty() || ranks == 1) return path;
  const fs::path p(path);
  return (p.parent_path() / (p.stem().string() + ".rank" + std::to_string(rank) + p.extension().string())).string();
}

// Adds frames [first + refs.size(), to) of this rank's windows from the files the ranks that
// computed them hand over, waiting for each. `end_marker(i)` names the file written when frame i's
// producer has made all its frames (a block can hold fewer frames than the size hint said), or is
// empty for a claimed frame, which will come. Stops early where a producer ended; returns the
// seconds spent waiting.
double take_handover(Segmenter& seg, const std::string& cache_dir, std::size_t first, std::size_t to,
                     const std::function<std::string(std::size_t)>& end_marker, std::vector<FrameRef>& refs,
                     std::size_t hint, const Callbacks& cb) {
  double waited = 0;
  std::error_code ec;
  for (std::size_t i = first + refs.size(); i < to; ++i) {
    const std::string leaf = std::to_string(i);
    const std::string bin = handover_path(cache_dir, leaf + ".bin");
    const std::string end = end_marker(i);
    const auto t0 = Clock::now();
    bool have = false;
    for (;;) {
      if ((have = fs::exists(bin, ec))) break;
      if (!end.empty() && fs::exists(end, ec)) {  // written after the producer's last frame
        have = fs::exists(bin, ec);
        break;
      }
      if (cb.should_abort && cb.should_abort()) throw Error(ErrorKind::Interrupted, "", "interrupted");
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    waited += std::chrono::duration<double>(Clock::now() - t0).count();
    if (!have) break;
    const std::string json = handover_path(cache_dir, leaf + ".json");
    FrameRef r = ref_from_json(read_file(json), json);
    r.index = first + refs.size();
    seg.add_computed_frame(read_file(bin), bin);
    refs.push_back(r);
    if (cb.progress) cb.progress("frames", refs.size(), hint);
  }
  return waited;
}

// Test hook: FRONTIER_SEG_TEST_SLOW_RANK=R:MS makes rank R spend MS more milliseconds on every
// frame it computes, so the tests can make either neighbour the slow one and check that the frames
// it loses to the other still give the labels of one process.
double test_delay_s(int rank) {
  const char* v = std::getenv("FRONTIER_SEG_TEST_SLOW_RANK");
  int r = -1, ms = 0;
  if (!v || std::sscanf(v, "%d:%d", &r, &ms) != 2 || r != rank || ms <= 0) return 0;
  return ms / 1000.0;
}

const char* const kInterruptedPainting = "interrupted while writing labels; rerun the same command with --resume to finish";

// The labels of frames that need no image (no overlay, video or bag) are painted and their PNGs
// encoded on every thread (~2 ms a frame, the paint and zlib, serial after the global stage).
// Frames are taken in order; progress and the frame list stay in frame order.
void paint_in_parallel(const std::function<LabelMap(std::size_t)>& labels_of, OutputWriter& out, const std::vector<FrameRef>& refs,
                       int threads, const std::string& outdir, const Callbacks& cb, nlohmann::json& frames) {
  const std::size_t n = refs.size();
  std::vector<nlohmann::json> done(n);  // null until its frame is written (a written frame is an object)
  std::atomic<std::size_t> next{0};
  std::atomic<bool> stop{false};
  std::exception_ptr failure;
  std::mutex mu;
  auto paint_one = [&](std::size_t i) {
    try {
      LabelMap lm = labels_of(i);
      nlohmann::json fj = out.write(refs[i], lm, nullptr);
      std::lock_guard<std::mutex> lock(mu);
      done[i] = std::move(fj);
    } catch (...) {
      std::lock_guard<std::mutex> lock(mu);
      if (!failure) failure = std::current_exception();
      stop = true;
    }
  };
  std::size_t reported = 0;
  auto report = [&] {  // the frames finished so far, in order, from the caller's thread
    for (;;) {
      {
        std::lock_guard<std::mutex> lock(mu);
        if (reported == n || done[reported].is_null()) return;
      }
      ++reported;
      if (cb.progress) cb.progress("paint", reported, n);
    }
  };
  {
    std::vector<std::thread> helpers;
    struct Join {  // when the frames are all taken, or however this block is left (a callback may throw)
      std::vector<std::thread>& threads;
      std::atomic<bool>& stop;
      ~Join() {
        stop = true;  // a helper finishes the frame it has and takes no other
        for (std::thread& t : threads) t.join();
      }
    } join{helpers, stop};
    for (int t = 1; t < threads; ++t) {
      try {
        helpers.emplace_back([&] {
          for (std::size_t i; !stop && (i = next++) < n;) paint_one(i);
        });
      } catch (const std::system_error&) {
        break;  // no more threads to be had: the others (this one at least) paint every frame
      }
    }
    // This thread paints too, and polls for an interruption (the callbacks stay on its thread).
    for (std::size_t i; !stop && (i = next++) < n;) {
      if (cb.should_abort && cb.should_abort()) {
        std::lock_guard<std::mutex> lock(mu);
        if (!failure) failure = std::make_exception_ptr(Error(ErrorKind::Interrupted, outdir, kInterruptedPainting));
        stop = true;
        break;
      }
      paint_one(i);
      report();
    }
  }
  if (failure) std::rethrow_exception(failure);
  report();
  for (nlohmann::json& fj : done) frames.push_back(std::move(fj));
}

// Sharded runs paint equal shares of the frames: a rank paints the frames of the windows it owns,
// and the windows' frames are not equal shares (160 frames at the default window of 100 on 2
// ranks: 100 and 60), so after the global stage the rank with fewer waited for the other's
// painting and PNG encoding, 0.09-0.1 s of a 5 s job. Frame i is painted by the rank whose
// equal-count part of the frames holds it; its owner sends that rank the frame's reference and
// paint table (Segmenter::paint_table: ~0.6 kB), the painter reads its superpixel map from the
// shared cache. Parts are contiguous and in rank order, so run.json's frame list stays in order.
// Returns the frames this rank paints, in order, with how to paint each. Collective: every rank
// calls it. Where the ranks' frames are not contiguous in rank order (not expected) each rank
// paints its own.
struct PaintJob {
  std::vector<FrameRef> refs;
  std::vector<std::size_t> own_index;           // the rank's frame index, or SIZE_MAX for a received one
  std::vector<Segmenter::PaintTable> received;  // by position, for the received ones
};
PaintJob balance_painting(Comm& comm, const Segmenter& seg, const std::vector<FrameRef>& refs, std::size_t first) {
  PaintJob job;
  const int rank = comm.rank(), ranks = comm.size();
  const std::size_t mine = refs.size();
  auto keep_own = [&] {
    job = PaintJob{};
    job.refs = refs;
    for (std::size_t i = 0; i < mine; ++i) job.own_index.push_back(first + i);
    job.received.resize(mine);
    return job;
  };
  const std::vector<std::string> parts = comm.allgather(std::to_string(first) + " " + std::to_string(mine));
  std::vector<std::size_t> firsts, counts;
  for (const std::string& p : parts) {
    unsigned long long f = 0, c = 0;
    if (std::sscanf(p.c_str(), "%llu %llu", &f, &c) != 2) return keep_own();
    firsts.push_back(f);
    counts.push_back(c);
  }
  std::size_t total = 0;
  for (int r = 0; r < ranks; ++r) {
    const std::size_t u = static_cast<std::size_t>(r);
    if (counts[u] > 0 && firsts[u] != firsts[0] + total) return keep_own();  // every rank decides alike
    total += counts[u];
  }
  const std::size_t base = firsts[0];
  auto painter = [&](std::size_t i) {  // frame i's rank: the equal-count part holding it
    return static_cast<int>(((i - base) * static_cast<std::size_t>(ranks)) / std::max<std::size_t>(total, 1));
  };
  // Per frame sent: [frame, width, height, table size, the frame's input position], the table,
  // the reference's size and the reference; to each painter only its own (Comm::alltoallv). The
  // painters' parts are contiguous in rank order, so frames in index order are already grouped by
  // their painter: one buffer, each rank's byte count beside it.
  const std::size_t R = static_cast<std::size_t>(ranks);
  std::string out;
  std::vector<std::size_t> send_bytes(R, 0), recv_bytes(R), one(R, 1);
  for (std::size_t i = 0; i < mine; ++i) {
    const std::size_t to = static_cast<std::size_t>(painter(first + i));
    if (static_cast<int>(to) == rank) continue;
    const Segmenter::PaintTable t = seg.paint_table(first + i);
    const std::string ref = ref_to_json(refs[i]).dump();
    const std::uint64_t head[5] = {t.index, static_cast<std::uint64_t>(t.width), static_cast<std::uint64_t>(t.height), t.lut.size(),
                                   refs[i].index};
    const std::size_t before = out.size();
    out.append(reinterpret_cast<const char*>(head), sizeof head);
    out.append(reinterpret_cast<const char*>(t.lut.data()), t.lut.size() * sizeof(std::uint16_t));
    const std::uint64_t n = ref.size();
    out.append(reinterpret_cast<const char*>(&n), sizeof n);
    out += ref;
    send_bytes[to] += out.size() - before;
  }
  comm.alltoallv(send_bytes.data(), one, recv_bytes.data(), one, sizeof(std::size_t));
  std::size_t total_in = 0;
  for (std::size_t b : recv_bytes) total_in += b;
  std::string blob(total_in, '\0');
  comm.alltoallv(out.data(), send_bytes, blob.data(), recv_bytes, 1);
  // What the others send this rank, by frame index; its own kept frames beside them.
  std::map<std::size_t, std::pair<FrameRef, Segmenter::PaintTable>> in;
  std::size_t o = 0;
  auto get = [&](void* p, std::size_t n) {
    if (o + n > blob.size()) throw std::runtime_error("paint hand-over between ranks cut short (internal error)");
    std::memcpy(p, blob.data() + o, n);
    o += n;
  };
  while (o < blob.size()) {
    std::uint64_t head[5], n = 0;
    get(head, sizeof head);
    Segmenter::PaintTable t;
    t.index = head[0];
    t.width = static_cast<int>(head[1]);
    t.height = static_cast<int>(head[2]);
    t.lut.resize(head[3]);
    get(t.lut.data(), t.lut.size() * sizeof(std::uint16_t));
    get(&n, sizeof n);
    std::string ref(n, '\0');
    get(ref.data(), n);
    FrameRef r = ref_from_json(ref, "paint hand-over");
    r.index = static_cast<std::size_t>(head[4]);
    in.emplace(static_cast<std::size_t>(t.index), std::make_pair(std::move(r), std::move(t)));
  }
  for (std::size_t i = 0; i < mine; ++i)
    if (painter(first + i) == rank) in.emplace(first + i, std::make_pair(refs[i], Segmenter::PaintTable{}));
  for (auto& [index, item] : in) {
    const bool own = index >= first && index < first + mine;
    job.refs.push_back(std::move(item.first));
    job.own_index.push_back(own ? index : SIZE_MAX);
    job.received.push_back(std::move(item.second));
  }
  return job;
}

}  // namespace

SegmentSummary run_segment(const SegmentJob& job, const Callbacks& cb) {
  const auto t_start = Clock::now();
  validate(job.params);
  Comm& comm = world();
  const int rank = comm.rank(), ranks = comm.size();
  if (ranks > 1 && job.online)
    throw Error(ErrorKind::InvalidArgument, "", "--online runs on one rank (start it without mpirun, or with -np 1)");
  std::unique_ptr<FrameSource> src = FrameSource::open(job.input, job.stride, job.topic);
  ensure_writable_dir(job.outdir);
  const std::string label_dir = (fs::path(job.outdir) / "labels").string();
  const std::string overlay_dir = (fs::path(job.outdir) / "overlay").string();
  const std::string cache_dir = (fs::path(job.outdir) / "cache").string();
  ensure_writable_dir(label_dir);
  if (job.overlay) ensure_writable_dir(overlay_dir);
  // Ranks that share a node share its cores: --threads 0 means this rank's share of them.
  int want_threads = job.params.threads;
  if (ranks > 1 && want_threads == 0) {
    const char* local = std::getenv("OMPI_COMM_WORLD_LOCAL_SIZE");
    if (!local) local = std::getenv("SLURM_NTASKS_PER_NODE");
    const int per_node = local ? std::max(1, std::atoi(local)) : 1;
    want_threads = rank_share(per_node);
  }
  const int threads = set_threads(want_threads);
  // The colour backbone's float Lab needs OpenCV's colour tables (~0.13 s to fill, one core):
  // filled on a second thread while the run sets up (the future waits for it when the run ends).
  // (SLICO's 8-bit Lab fills only the tables it reads: superpixels/lab8.)
  std::future<void> lab_tables;
  if (job.backbone.name == "color") lab_tables = std::async(std::launch::async, prepare_lab_tables);
  std::unique_ptr<Backbone> backbone = make_backbone(job.backbone);
  if (const std::string w = precision_warning(job.backbone.precision); !w.empty() && cb.log) cb.log(LogLevel::Warning, w);
  if (job.params.superpixels.size < backbone->min_input_size())
    throw Error(ErrorKind::InvalidArgument, "",
                "--size " + std::to_string(job.params.superpixels.size) + " is too small for the " + backbone->name() +
                    " backbone (needs >= " + std::to_string(backbone->min_input_size()) + ")");

  // The cache belongs to one input and parameter set: resume only into a matching one.
  const std::string manifest_path = (fs::path(cache_dir) / "manifest.json").string();
  const std::string skipped_path =
      (fs::path(cache_dir) / (ranks > 1 ? "skipped." + std::to_string(rank) + ".json" : "skipped.json")).string();
  std::error_code ec;
  const nlohmann::json fingerprint = {
      {"input", fs::absolute(job.input).lexically_normal().string()}, {"topic", job.topic}, {"stride", job.stride}, {"skip_bad", job.skip_bad},
      {"params", params_to_json(job.params)}, {"backbone", job.backbone.name},
      {"weights", job.backbone.weights.empty() ? "" : fs::absolute(job.backbone.weights).string()},
      {"layer", job.backbone.layer}, {"precision", backbone->precision()}, {"version", 1}};
  SegmentSummary sum;
  if (job.resume) {
    if (!fs::exists(manifest_path, ec))
      throw Error(ErrorKind::Input, manifest_path, "nothing to resume: OUTDIR holds no cache of an interrupted run");
    nlohmann::json m = nlohmann::json::parse(read_file(manifest_path), nullptr, false);
    if (m.is_discarded() || m != fingerprint)
      throw Error(ErrorKind::InvalidArgument, manifest_path,
                  "the cached run used another input or other parameters; rerun without --resume to start afresh");
    // The skipped frames recorded so far (every rank's file: the rank count may have changed).
    if (rank == 0)
      for (fs::directory_iterator it(cache_dir, ec), end; !ec && it != end; it.increment(ec)) {
        const std::string f = it->path().filename().string();
        if (f.rfind("skipped", 0) != 0 || it->path().extension() != ".json") continue;
        nlohmann::json sk = nlohmann::json::parse(read_file(it->path().string()), nullptr, false);
        if (sk.is_array())
          for (const auto& e : sk)
            if (e.is_string()) sum.skipped.push_back(e.get<std::string>());
      }
  } else if (rank == 0) {
    fs::remove_all(cache_dir, ec);
    ensure_writable_dir(cache_dir);
    write_text_atomic(manifest_path, fingerprint.dump(2) + "\n");
  }
  // An earlier run's labels, overlays and evaluation go before this one writes anything (after the
  // checks above, so a mistyped command leaves them): the folder never mixes two runs' frames.
  if (rank == 0) {
    const std::size_t removed = remove_previous_run(job.outdir);
    if (removed > 0 && cb.log)
      cb.log(LogLevel::Info, job.outdir + ": removed the " + std::to_string(removed) + " files of the earlier run there");
  }
  // Frames handed between ranks are always recomputed: a stale end marker of an earlier run with
  // another rank count would end a wait too early.
  if (rank == 0) fs::remove_all(fs::path(cache_dir) / "frames", ec);
  comm.barrier();  // the cache is ready before any rank writes into it

  // Sharded: each rank decodes only its own block.
  // Every rank must split alike: by the exact frame count where the source can know it (a video
  // without a frame count in its container would otherwise be split by duration x rate).
  const std::size_t exact_n = ranks > 1 ? src->exact_size() : 0;
  const std::size_t n_input = exact_n > 0 ? exact_n : src->size_hint();
  const Shard shard = shard_of(n_input, job, rank, ranks);

  Segmenter seg(job.params, *backbone, cache_dir, cb);
  std::size_t handed_over = 0, received = 0;  // frames computed here for another rank's window, and the reverse
  std::size_t painted = 0;                     // frames whose labels this rank wrote
  std::size_t given = 0;                       // frames of this rank's run a neighbour took
  double decode_s = 0;
  cv::Mat bgr;
  FrameRef ref;
  // This rank's run of frames is [shard.begin, run_end); its windows' frames [first_frame, own_end).
  const std::size_t run_end = std::min(shard.end, n_input), own_end = std::min(shard.end_frame, n_input);
  const std::size_t window = shard_window(job);
  const double share = shard_share(job);
  // Local k-means still to run, in frames, once the run has reached frame x.
  auto kmeans_left = [&](std::size_t x) {
    const std::size_t from = std::max(shard.first_frame, x / window * window);
    return own_end > from ? share * static_cast<double>(own_end - from) : 0.0;
  };
  auto hand_over = [&](std::size_t index, const FrameRef& r, const std::string& bytes) {
    const std::string leaf = std::to_string(index);
    write_text_atomic(handover_path(cache_dir, leaf + ".json"), ref_to_json(r).dump());
    write_file_atomic(handover_path(cache_dir, leaf + ".bin"), bytes.data(), bytes.size());
  };
  if (ranks > 1) seg.distribute(comm, shard.first_window, shard.first_frame);
  // Frames move between neighbours' runs (temporal/steal) where a frame can be read by its index
  // and every rank numbers the frames alike (a skipped bad frame shifts the numbering). A bag's
  // index counts the messages of a chunk that --skip-bad would pass unread, so such a bag is read
  // in order there.
  const bool index_seek = !(job.skip_bad && bag::is_bag_path(job.input));
  const bool seekable = ranks > 1 && index_seek && src->seek(shard.begin);
  WorkStealing::Run prev_run, next_run;
  if (rank > 0) prev_run = {shard_of(n_input, job, rank - 1, ranks).first_frame, shard.begin};
  if (rank + 1 < ranks) {
    const Shard next = shard_of(n_input, job, rank + 1, ranks);
    next_run = {next.first_frame, std::min(next.end, n_input)};
  }
  // Stealing needs the frames' count exactly: a neighbour takes frames from the far end of a run.
  WorkStealing steal(cache_dir + "/frames", rank, seekable && exact_n > 0 && !job.skip_bad, prev_run, next_run, test_delay_s(rank));
  std::unique_ptr<FrameSource> steal_src;  // the thief's own reader, opened at the first frame taken
  auto compute_taken = [&](std::size_t i) {
    if (!steal_src) steal_src = FrameSource::open(job.input, job.stride, job.topic);
    const auto t0 = Clock::now();
    FrameRef r;
    if (!steal_src->seek(i) || !steal_src->next(bgr, r))
      throw Error(ErrorKind::Input, job.input, "frame " + std::to_string(i) + " is missing (the input changed while it was read?)");
    hand_over(i, r, seg.compute_frame(view_of(bgr, PixelFormat::BGR8), i, r.input, r.name));
    steal.frame_done(t0);
    if (i < shard.begin) steal.publish(shard.first_frame, kmeans_left(shard.first_frame));  // where this rank's run goes on
  };
  auto aborted = [&] { return cb.should_abort && cb.should_abort(); };
  // After this rank's own run: from either neighbour.
  auto steal_around = [&](double own_left) {
    if (rank > 0) steal.take(true, own_left, true, compute_taken, aborted);
    if (rank + 1 < ranks) steal.take(false, own_left, true, compute_taken, aborted);
  };
  if (ranks > 1) {
    FrameRef r;
    for (std::size_t i = 0; !seekable && i < shard.begin && src->skip(r); ++i) {
    }
    // The frames of the previous rank's last window first: its owner waits for them.
    ensure_writable_dir(cache_dir + "/frames");
    Prefetcher prefetch(*src, job.skip_bad, shard.foreign());
    for (;;) {
      auto t0 = Clock::now();
      if (!prefetch.next(bgr, ref, sum.skipped, cb)) break;
      decode_s += std::chrono::duration<double>(Clock::now() - t0).count();
      const std::size_t index = shard.begin + handed_over++;
      hand_over(index, ref, seg.compute_frame(view_of(bgr, PixelFormat::BGR8), index, ref.input, ref.name));
      steal.frame_done(t0);
      steal.publish(index + 1, kmeans_left(index + 1));
    }
    write_text_atomic(handover_path(cache_dir, "end." + std::to_string(rank)), std::to_string(handed_over));
    if (!sum.skipped.empty()) write_text_atomic(skipped_path, nlohmann::json(sum.skipped).dump() + "\n");
    // Then, while the previous rank is slower, the far end of its run.
    if (rank > 0 && steal.spf() > 0)
      steal.take(true, static_cast<double>(run_end - std::min(run_end, shard.first_frame)) + kmeans_left(shard.first_frame), false,
                 compute_taken, aborted);
  }
  double wait_s = 0;  // waiting for frames of the next block
  std::vector<FrameRef> refs;
  const std::size_t first = shard.first_frame;
  const std::size_t hint = shard.end_frame != SIZE_MAX ? shard.end_frame - first : n_input > first ? n_input - first : 0;
  for (int w = shard.first_window; w < shard.end_window; ++w) {
    const auto frames = seg.resume_window(w);
    if (frames.empty()) break;
    ++sum.resumed_windows;
    for (const auto& f : frames) {
      FrameRef r;
      r.index = first + refs.size();
      r.input = f.first;
      r.name = f.second;
      refs.push_back(r);
    }
  }
  if (!refs.empty()) {
    // Move the source past the frames the cached windows hold: by index where the source has one
    // (a long video's frames are not decoded again), else by reading past them.
    FrameRef r;
    bool found = false;
    if (index_seek && src->seek(refs.back().index) && src->skip(r)) found = r.input == refs.back().input;
    else
      while (src->skip(r))
        if (r.input == refs.back().input) {
          found = true;
          break;
        }
    if (!found) throw Error(ErrorKind::Input, job.input, "the input no longer holds the frames of the cached windows");
    if (cb.log) cb.log(LogLevel::Info, "resumed " + std::to_string(sum.resumed_windows) + " cached windows (" +
                                          std::to_string(refs.size()) + " frames)");
  }
  SegmentJob rank_job = job;
  rank_job.video = per_rank(job.video, rank, ranks);
  rank_job.output_bag = per_rank(job.output_bag, rank, ranks);
  OutputWriter out(rank_job, src->fps());
  nlohmann::json frames = nlohmann::json::array();
  std::unique_ptr<OnlineSegmenter> online;
  // Online, a stream may run for hours: a frame's reference waits in `pending` only until its
  // labels are written, and its run.json entry goes to a spill file that run.json is assembled
  // from at the end, so nothing is kept per frame (1000 frames at --window 10 grew peak RSS by
  // ~1 KB per frame before).
  struct Pending {
    FrameRef ref;
    cv::Mat image;  // for overlays, the video and the bag
    Clock::time_point taken;
  };
  std::map<std::size_t, Pending> pending;
  std::size_t streamed = 0;  // frames taken online (`refs` holds the offline ones)
  bool stream_interrupted = false;
  std::string stream_topic;  // the first online frame's topic
  const std::string spill_path = (fs::path(cache_dir) / "online_frames.jsonl").string();
  std::ofstream spill;
  if (job.online) {
    online = std::make_unique<OnlineSegmenter>(job.params, *backbone, job.online_params, cb);
    ensure_writable_dir(cache_dir);
    spill.open(spill_path, std::ios::trunc);
    if (!spill) throw Error(ErrorKind::Output, spill_path, "cannot create");
  }
  auto emit = [&](std::vector<EmittedFrame> done) {
    for (EmittedFrame& e : done) {
      auto it = pending.find(e.index);
      if (it == pending.end()) throw Error(ErrorKind::Output, job.outdir, "internal: frame " + std::to_string(e.index) + " emitted twice");
      const cv::Mat* img = it->second.image.empty() ? nullptr : &it->second.image;
      spill << out.write(it->second.ref, e.labels, img).dump() << '\n';
      if (!spill) throw Error(ErrorKind::Output, spill_path, "write failed");
      if (job.on_frame_written) job.on_frame_written(e.index, std::chrono::duration<double>(Clock::now() - it->second.taken).count());
      pending.erase(it);
    }
  };
  try {
    const std::size_t own = shard.end == SIZE_MAX ? SIZE_MAX : shard.end - first > refs.size() ? shard.end - first - refs.size() : 0;
    const std::size_t skipped_before = sum.skipped.size();
    auto take = [&](Prefetcher& prefetch) {
      auto t0 = Clock::now();
      const std::size_t nskipped = sum.skipped.size();
      if (!prefetch.next(bgr, ref, sum.skipped, cb)) return false;
      if (sum.skipped.size() != nskipped && !job.online) write_text_atomic(skipped_path, nlohmann::json(sum.skipped).dump() + "\n");
      decode_s += std::chrono::duration<double>(Clock::now() - t0).count();
      ref.index = first + refs.size() + streamed;
      if (!steal.claim(ref.index)) return false;  // a neighbour took the rest of the run
      if (online) {
        if (streamed++ == 0) stream_topic = ref.topic;
        pending[ref.index] = {ref, out.needs_images() ? bgr.clone() : cv::Mat(), t0};
        emit(online->push(view_of(bgr, PixelFormat::BGR8)));
      } else {
        refs.push_back(ref);
        const double clustering_s = seg.times().local_clustering;
        if (steal.on() && ref.index + 1 == own_end && own_end == run_end) {
          // The frame that closes this rank's last window: take frames from a slower neighbour
          // before that window's k-means, which only this rank can run (at window 40 on 2 ranks
          // the neighbour was otherwise still on its frames when this rank finished clustering).
          const std::string bytes = seg.compute_frame(view_of(bgr, PixelFormat::BGR8), ref.index, ref.input, ref.name);
          steal.frame_done(t0);
          steal.publish(run_end, 0);
          steal_around(kmeans_left(ref.index));
          seg.add_computed_frame(bytes, ref.input);
        } else {
          seg.add_frame(view_of(bgr, PixelFormat::BGR8), ref.input, ref.name);
          steal.frame_done(t0, seg.times().local_clustering - clustering_s);
          steal.publish(ref.index + 1, kmeans_left(ref.index + 1));
        }
      }
      if (cb.progress) cb.progress("frames", refs.size() + streamed, hint);
      return true;
    };
    {
      Prefetcher prefetch(*src, job.skip_bad, own);
      while (take(prefetch)) {
      }
    }
    if (steal.on()) {
      // While a neighbour is slower, the far end of its run; then the frames of this rank's run
      // that a neighbour took (claimed, so they will come).
      steal.publish(run_end, kmeans_left(run_end));  // this rank's run is over
      steal_around(kmeans_left(run_end));
      if (first + refs.size() < run_end) {
        given = run_end - first - refs.size();
        wait_s += take_handover(seg, cache_dir, first, run_end, [](std::size_t) { return std::string(); }, refs, hint, cb);
      }
    }
    // The rest of this rank's last window lies in the next block(s).
    if (shard.end_frame != SIZE_MAX && first + refs.size() < shard.end_frame) {
      if (sum.skipped.size() == skipped_before) {
        const std::size_t before = refs.size();
        auto producer_end = [&](std::size_t i) { return handover_path(cache_dir, "end." + std::to_string(shard.producer(i))); };
        wait_s += take_handover(seg, cache_dir, first, shard.end_frame, producer_end, refs, hint, cb);
        received = refs.size() - before;
      } else {
        // Frames skipped here moved this block's numbering off the next one's: decode the rest of
        // the window here (labels may then differ from one process's, as with any skipped frame).
        Prefetcher prefetch(*src, job.skip_bad, shard.end_frame - first - refs.size());
        while (take(prefetch)) {
        }
      }
    }
    if (refs.empty() && streamed == 0 && ranks == 1) throw Error(ErrorKind::Input, job.input, "no frame could be decoded");
    if (online) emit(online->flush());
    else seg.finish();
  } catch (const Error& e) {
    if (e.kind() != ErrorKind::Interrupted) throw;
    if (!job.online) {
      std::size_t done = 0;
      for (fs::directory_iterator it(fs::path(cache_dir) / "windows", ec), end; !ec && it != end; it.increment(ec)) ++done;
      throw Error(ErrorKind::Interrupted, job.outdir,
                  "interrupted with " + std::to_string(done) + " finished windows cached; rerun the same command with --resume to continue");
    }
    // A stream is stopped by a signal (Ctrl-C on `stream`): what it wrote is final, so its
    // run.json, video and bag are finished below for those frames; the frames still waiting in
    // the bank's delay have no labels and are left out.
    stream_interrupted = true;
  }

  // With --skip-bad, a rank that skipped frames filled its last window from the next rank's block,
  // whose first frames that rank also decoded as its own: each such frame was labelled and listed
  // twice (30 run.json entries for 29 good frames, two ranks writing one label file). The earlier
  // rank keeps it, as one process numbers it; the later one clusters it in its window but paints
  // and lists it no more. At most the earlier ranks' skipped count of leading frames can overlap.
  std::size_t paint_first = first;
  if (ranks > 1 && job.skip_bad && !online) {
    const std::vector<std::string> tails =
        comm.allgather(std::to_string(sum.skipped.size()) + " " + (refs.empty() ? std::string() : refs.back().input));
    std::size_t lead = 0, reach = 0;
    for (int q = 0; q < rank; ++q) {
      const std::string& t = tails[static_cast<std::size_t>(q)];
      const std::size_t sp = t.find(' ');
      reach += static_cast<std::size_t>(std::strtoull(t.c_str(), nullptr, 10));
      const std::string last = t.substr(sp + 1);
      if (last.empty()) continue;
      for (std::size_t i = lead; i < std::min(refs.size(), reach); ++i)
        if (refs[i].input == last) {
          lead = i + 1;
          break;
        }
    }
    refs.erase(refs.begin(), refs.begin() + static_cast<std::ptrdiff_t>(lead));
    paint_first += lead;
  }

  if (!online) {
    // Paint: label PNGs at original resolution; overlays and video need the frames again, read lazily.
    std::unique_ptr<FrameSource> again;
    // Frames of resumed windows are known by input and name only: a bag is read again for their
    // stamps and frame ids (the frames read in this run carry them already).
    if (out.needs_images() || (sum.resumed_windows > 0 && bag::is_bag_path(job.input))) {
      again = FrameSource::open(job.input, job.stride, job.topic);
      FrameRef r;
      if (!index_seek || !again->seek(first))
        for (std::size_t i = 0; i < first && again->skip(r); ++i) {
        }
    }
    // Only where every rank takes this path (a collective): a bag's resumed windows, which decide
    // `again`, are a rank's own.
    if (!again && ranks > 1 && !out.needs_images() && !bag::is_bag_path(job.input)) {
      const PaintJob pj = balance_painting(comm, seg, refs, paint_first);
      painted = pj.refs.size();
      paint_in_parallel(
          [&](std::size_t i) { return pj.own_index[i] != SIZE_MAX ? seg.labels(pj.own_index[i]) : seg.labels_from(pj.received[i]); },
          out, pj.refs, threads, job.outdir, cb, frames);
    } else if (!again) {
      painted = refs.size();
      paint_in_parallel([&](std::size_t i) { return seg.labels(paint_first + i); }, out, refs, threads, job.outdir, cb, frames);
    } else {
      painted = refs.size();
      // In order, one frame at a time: the input is read again beside the labels.
      for (std::size_t i = 0; i < refs.size(); ++i) {
        if (cb.should_abort && cb.should_abort()) throw Error(ErrorKind::Interrupted, job.outdir, kInterruptedPainting);
        LabelMap lm = seg.labels(paint_first + i);
        cv::Mat img;
        FrameRef r2;
        while (next_frame(*again, img, r2, true, nullptr, cb) && r2.input != refs[i].input) {
        }
        if (r2.input != refs[i].input) img.release();
        else refs[i] = r2;  // the stamps and frame id (resumed windows cache only input and name)
        refs[i].index = paint_first + i;
        frames.push_back(out.write(refs[i], lm, img.empty() ? nullptr : &img));
        if (cb.progress) cb.progress("paint", i + 1, refs.size());
      }
    }
  }
  out.close();

  const StageTimes& t = online ? online->times() : seg.times();
  nlohmann::json run;
  run["tool"] = "frontier-seg";
  run["version"] = FS_VERSION;
  run["command_line"] = job.command_line;
  run["input"] = job.input;
  {
    // Frame inputs are recorded as given; where they are relative, eval and report run from another
    // folder resolve them against this one.
    std::error_code cwd_ec;
    const fs::path cwd = fs::current_path(cwd_ec);
    if (!cwd_ec) run["cwd"] = cwd.string();
  }
  if (!job.topic.empty() || bag::is_bag_path(job.input))
    run["topic"] = online ? (streamed ? stream_topic : job.topic) : refs.empty() ? job.topic : refs[0].topic;
  run["stride"] = job.stride;
  run["mode"] = job.params.per_frame ? "per-frame" : (job.online ? "online" : "temporal");
  run["params"] = params_to_json(job.params);
  run["threads_used"] = threads;
  run["backbone"] = {{"name", backbone->name()}, {"description", backbone->describe()}, {"dim", backbone->dim()},
                     {"weights", job.backbone.weights}, {"layer", job.backbone.layer},
                     {"precision", backbone->precision()}, {"precision_requested", job.backbone.precision},
                     {"isa", backbone_isa()}};
  const double total = std::chrono::duration<double>(Clock::now() - t_start).count();
  run["timings_s"] = {{"decode", decode_s + t.decode}, {"superpixels", t.superpixels}, {"features", t.features},
                      {"pooling", t.pooling}, {"local_clustering", t.local_clustering}, {"wait_for_frames", wait_s},
                      {"global_clustering", t.global_clustering}, {"paint", t.paint}, {"total", total}};
  if (const double mib = peak_rss_mib(); mib >= 0) run["peak_rss_mib"] = mib;
  run["clusters"] = online ? online->clusters() : seg.clusters();
  if (!online) run["cluster_sizes"] = seg.cluster_sizes();
  if (online) {
    const OnlineParams& op = job.online_params;
    run["online"] = {{"update", op.update}, {"reservoir", op.reservoir}, {"refit_iterations", op.refit_iterations}, {"novelty", op.novelty},
                     {"initial_fraction", op.initial_fraction}, {"commit_delay", op.commit_delay}, {"merges", op.merges},
                     {"seeding_trials", op.seeding_trials},
                     {"window", job.params.window}, {"latency_frames", (1 + op.commit_delay) * job.params.window},
                     {"ids_issued", online->ids_issued()}};
  }
  if (!job.video.empty()) run["video"] = rank_job.video;
  if (!job.output_bag.empty()) run["output_bag"] = rank_job.output_bag;
  std::size_t n_frames = refs.size() + streamed;
  if (ranks > 1) {
    // Rank 0 writes run.json with every rank's frames (in rank order = frame order), skipped
    // inputs, timings and peak memory.
    const nlohmann::json mine = {{"rank", rank}, {"frames", frames}, {"skipped", sum.skipped},
                                 {"first_frame", first}, {"frame_count", refs.size()}, {"resumed_windows", sum.resumed_windows},
                                 {"block_first_frame", shard.begin}, {"frames_handed_over", handed_over}, {"frames_received", received},
                                 {"frames_taken", steal.taken()}, {"frames_given", given}, {"frames_painted", painted},
                                 {"timings_s", run["timings_s"]}, {"peak_rss_mib", peak_rss_mib()},
                                 {"global_bytes_per_iteration", seg.global_bytes_per_iteration()},
                                 {"video", rank_job.video}, {"output_bag", rank_job.output_bag}};
    frames = nlohmann::json::array();
    std::vector<std::string> skipped;
    nlohmann::json per = nlohmann::json::array();
    n_frames = 0;
    for (const std::string& part : comm.allgather(mine.dump())) {
      nlohmann::json j = nlohmann::json::parse(part);
      for (auto& f : j["frames"]) frames.push_back(f);
      for (auto& k : j["skipped"])
        if (std::find(skipped.begin(), skipped.end(), k.get<std::string>()) == skipped.end()) skipped.push_back(k.get<std::string>());
      n_frames += j["frame_count"].get<std::size_t>();
      j.erase("frames");
      j.erase("skipped");
      per.push_back(j);
    }
    for (const auto& k : sum.skipped)
      if (std::find(skipped.begin(), skipped.end(), k) == skipped.end()) skipped.push_back(k);
    sum.skipped = skipped;
    run["mpi"] = {{"ranks", ranks}, {"per_rank", per}};
    if (!job.video.empty()) run["video"] = nullptr, run["videos"] = nlohmann::json::array();
    if (!job.output_bag.empty()) run["output_bag"] = nullptr, run["output_bags"] = nlohmann::json::array();
    for (const auto& r : per) {
      if (!job.video.empty()) run["videos"].push_back(r["video"]);
      if (!job.output_bag.empty()) run["output_bags"].push_back(r["output_bag"]);
    }
  }
  run["skipped"] = sum.skipped;
  const std::string run_path = (fs::path(job.outdir) / "run.json").string();
  if (stream_interrupted) {
    run["interrupted"] = true;
    run["frames_without_labels"] = pending.size();
  }
  if (online) {
    spill.close();
    if (!spill) throw Error(ErrorKind::Output, spill_path, "write failed");
    write_run_json_streaming(run_path, run, spill_path);
  } else {
    run["frames"] = frames;
    if (rank == 0) write_text_atomic(run_path, run.dump(2) + "\n");
  }
  comm.barrier();  // every rank is done with the cache
  if (!job.keep_cache && rank == 0) fs::remove_all(cache_dir, ec);
  if (rank == 0 && cb.log) {
    // Files in labels/ that no run.json names (the user's own, or an interrupted run's that was
    // not resumed) are not ours to remove; say so, since a glob over the folder would take them.
    const std::size_t listed = online ? streamed - pending.size() : frames.size();
    std::size_t present = 0;
    for (fs::directory_iterator it(label_dir, ec), end; !ec && it != end; it.increment(ec)) ++present;
    if (present > listed)
      cb.log(LogLevel::Warning, label_dir + " holds " + std::to_string(present - listed) + (present - listed == 1 ? " file" : " files") +
                                    " this run did not write (its frames are the ones run.json lists)");
  }
  if (stream_interrupted)
    throw Error(ErrorKind::Interrupted, job.outdir,
                "interrupted after " + std::to_string(streamed) + " frames: run.json lists the " + std::to_string(streamed - pending.size()) +
                    " whose labels were written (the last " + std::to_string(pending.size()) + " were still waiting for theirs)");
  run["resumed_windows"] = sum.resumed_windows;
  sum.frames = n_frames;
  sum.clusters = online ? online->clusters() : seg.clusters();
  sum.seconds = total;
  return sum;
}

}  // namespace frontier_seg

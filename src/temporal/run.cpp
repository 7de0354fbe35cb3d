// The whole `segment` job: frame source -> Segmenter -> label PNGs, overlays and run.json.
#include <chrono>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "common/threads.hpp"
#include "frontier_seg/error.hpp"
#include "frontier_seg/segmenter.hpp"
#include "io/atomic_file.hpp"
#include "io/frame_source.hpp"
#include "io/image_convert.hpp"
#include "io/label_io.hpp"
#include "io/run_json.hpp"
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

}  // namespace

SegmentSummary run_segment(const SegmentJob& job, const Callbacks& cb) {
  const auto t_start = Clock::now();
  validate(job.params);
  std::unique_ptr<FrameSource> src = FrameSource::open(job.input, job.stride);
  ensure_writable_dir(job.outdir);
  const std::string label_dir = (fs::path(job.outdir) / "labels").string();
  const std::string overlay_dir = (fs::path(job.outdir) / "overlay").string();
  const std::string cache_dir = (fs::path(job.outdir) / "cache").string();
  ensure_writable_dir(label_dir);
  if (job.overlay) ensure_writable_dir(overlay_dir);
  const int threads = set_threads(job.params.threads);
  std::unique_ptr<Backbone> backbone = make_backbone(job.backbone);
  if (job.params.superpixels.size < backbone->min_input_size())
    throw Error(ErrorKind::InvalidArgument, "",
                "--size " + std::to_string(job.params.superpixels.size) + " is too small for the " + backbone->name() +
                    " backbone (needs >= " + std::to_string(backbone->min_input_size()) + ")");

  // The cache belongs to one input and parameter set: resume only into a matching one.
  const std::string manifest_path = (fs::path(cache_dir) / "manifest.json").string();
  const std::string skipped_path = (fs::path(cache_dir) / "skipped.json").string();
  std::error_code ec;
  const nlohmann::json fingerprint = {
      {"input", fs::absolute(job.input).lexically_normal().string()}, {"stride", job.stride}, {"skip_bad", job.skip_bad},
      {"params", params_to_json(job.params)}, {"backbone", job.backbone.name},
      {"weights", job.backbone.weights.empty() ? "" : fs::absolute(job.backbone.weights).string()},
      {"layer", job.backbone.layer}, {"version", 1}};
  SegmentSummary sum;
  if (job.resume) {
    if (!fs::exists(manifest_path, ec))
      throw Error(ErrorKind::Input, manifest_path, "nothing to resume: OUTDIR holds no cache of an interrupted run");
    nlohmann::json m = nlohmann::json::parse(read_file(manifest_path), nullptr, false);
    if (m.is_discarded() || m != fingerprint)
      throw Error(ErrorKind::InvalidArgument, manifest_path,
                  "the cached run used another input or other parameters; rerun without --resume to start afresh");
    if (fs::exists(skipped_path, ec)) {
      nlohmann::json sk = nlohmann::json::parse(read_file(skipped_path), nullptr, false);
      if (sk.is_array())
        for (const auto& e : sk)
          if (e.is_string()) sum.skipped.push_back(e.get<std::string>());
    }
  } else {
    fs::remove_all(cache_dir, ec);
    ensure_writable_dir(cache_dir);
    write_text_atomic(manifest_path, fingerprint.dump(2) + "\n");
  }

  Segmenter seg(job.params, *backbone, cache_dir, cb);
  std::vector<FrameRef> refs;
  const std::size_t hint = src->size_hint();
  for (int w = 0;; ++w) {
    const auto frames = seg.resume_window(w);
    if (frames.empty()) break;
    ++sum.resumed_windows;
    for (const auto& f : frames) {
      FrameRef r;
      r.index = refs.size();
      r.input = f.first;
      r.name = f.second;
      refs.push_back(r);
    }
  }
  if (!refs.empty()) {
    // Move the source past the frames the cached windows hold, without decoding them.
    FrameRef r;
    bool found = false;
    while (src->skip(r))
      if (r.input == refs.back().input) {
        found = true;
        break;
      }
    if (!found) throw Error(ErrorKind::Input, job.input, "the input no longer holds the frames of the cached windows");
    if (cb.log) cb.log(LogLevel::Info, "resumed " + std::to_string(sum.resumed_windows) + " cached windows (" +
                                          std::to_string(refs.size()) + " frames)");
  }
  double decode_s = 0;
  cv::Mat bgr;
  FrameRef ref;
  try {
    for (;;) {
      auto t0 = Clock::now();
      const std::size_t nskipped = sum.skipped.size();
      if (!next_frame(*src, bgr, ref, job.skip_bad, &sum.skipped, cb)) break;
      if (sum.skipped.size() != nskipped) write_text_atomic(skipped_path, nlohmann::json(sum.skipped).dump() + "\n");
      decode_s += std::chrono::duration<double>(Clock::now() - t0).count();
      ref.index = refs.size();
      seg.add_frame(view_of(bgr, PixelFormat::BGR8), ref.input, ref.name);
      refs.push_back(ref);
      if (cb.progress) cb.progress("frames", refs.size(), hint);
    }
    if (refs.empty()) throw Error(ErrorKind::Input, job.input, "no frame could be decoded");
    seg.finish();
  } catch (const Error& e) {
    if (e.kind() != ErrorKind::Interrupted) throw;
    std::size_t done = 0;
    for (fs::directory_iterator it(fs::path(cache_dir) / "windows", ec), end; !ec && it != end; it.increment(ec)) ++done;
    throw Error(ErrorKind::Interrupted, job.outdir,
                "interrupted with " + std::to_string(done) + " finished windows cached; rerun the same command with --resume to continue");
  }

  // Paint: label PNGs at original resolution; overlays need the frames again, read lazily.
  std::unique_ptr<FrameSource> again;
  if (job.overlay) again = FrameSource::open(job.input, job.stride);
  nlohmann::json frames = nlohmann::json::array();
  for (std::size_t i = 0; i < refs.size(); ++i) {
    if (cb.should_abort && cb.should_abort())
      throw Error(ErrorKind::Interrupted, job.outdir, "interrupted while writing labels; rerun the same command with --resume to finish");
    LabelMap lm = seg.labels(i);
    cv::Mat lab(lm.height, lm.width, CV_16U, lm.labels.data());
    const std::string rel = "labels/" + refs[i].name + ".png";
    write_label_png((fs::path(job.outdir) / rel).string(), lab);
    nlohmann::json fj = {{"index", i}, {"input", refs[i].input}, {"labels", rel}};
    if (again) {
      cv::Mat img;
      FrameRef r2;
      while (next_frame(*again, img, r2, true, nullptr, cb) && r2.input != refs[i].input) {
      }
      if (!img.empty() && r2.input == refs[i].input) {
        const std::string orel = "overlay/" + refs[i].name + ".jpg";
        write_image_atomic((fs::path(job.outdir) / orel).string(), overlay(img, lab), {cv::IMWRITE_JPEG_QUALITY, 90});
        fj["overlay"] = orel;
      }
    }
    frames.push_back(fj);
    if (cb.progress) cb.progress("paint", i + 1, refs.size());
  }

  const StageTimes& t = seg.times();
  nlohmann::json run;
  run["tool"] = "frontier-seg";
  run["version"] = "0.1.0";
  run["command_line"] = job.command_line;
  run["input"] = job.input;
  run["stride"] = job.stride;
  run["mode"] = job.params.per_frame ? "per-frame" : "temporal";
  run["params"] = params_to_json(job.params);
  run["threads_used"] = threads;
  run["backbone"] = {{"name", backbone->name()}, {"description", backbone->describe()}, {"dim", backbone->dim()},
                     {"weights", job.backbone.weights}, {"layer", job.backbone.layer}};
  const double total = std::chrono::duration<double>(Clock::now() - t_start).count();
  run["timings_s"] = {{"decode", decode_s + t.decode}, {"superpixels", t.superpixels}, {"features", t.features},
                      {"pooling", t.pooling}, {"local_clustering", t.local_clustering},
                      {"global_clustering", t.global_clustering}, {"paint", t.paint}, {"total", total}};
  run["clusters"] = seg.clusters();
  run["cluster_sizes"] = seg.cluster_sizes();
  run["skipped"] = sum.skipped;
  run["frames"] = frames;
  write_text_atomic((fs::path(job.outdir) / "run.json").string(), run.dump(2) + "\n");
  if (!job.keep_cache) fs::remove_all(cache_dir, ec);
  run["resumed_windows"] = sum.resumed_windows;
  sum.frames = refs.size();
  sum.clusters = seg.clusters();
  sum.seconds = total;
  return sum;
}

}  // namespace frontier_seg

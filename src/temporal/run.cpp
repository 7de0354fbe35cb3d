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

  Segmenter seg(job.params, *backbone, cache_dir, cb);
  SegmentSummary sum;
  std::vector<FrameRef> refs;
  const std::size_t hint = src->size_hint();
  double decode_s = 0;
  cv::Mat bgr;
  FrameRef ref;
  for (;;) {
    auto t0 = Clock::now();
    if (!next_frame(*src, bgr, ref, job.skip_bad, &sum.skipped, cb)) break;
    decode_s += std::chrono::duration<double>(Clock::now() - t0).count();
    seg.add_frame(view_of(bgr, PixelFormat::BGR8));
    refs.push_back(ref);
    if (cb.progress) cb.progress("frames", refs.size(), hint);
  }
  if (refs.empty()) throw Error(ErrorKind::Input, job.input, "no frame could be decoded");
  seg.finish();

  // Paint: label PNGs at original resolution; overlays need the frames again, read lazily.
  std::unique_ptr<FrameSource> again;
  if (job.overlay) again = FrameSource::open(job.input, job.stride);
  nlohmann::json frames = nlohmann::json::array();
  for (std::size_t i = 0; i < refs.size(); ++i) {
    if (cb.should_abort && cb.should_abort()) throw Error(ErrorKind::Interrupted, "", "interrupted");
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
  if (!job.keep_cache) {
    std::error_code ec;
    fs::remove_all(cache_dir, ec);
  }
  sum.frames = refs.size();
  sum.clusters = seg.clusters();
  sum.seconds = total;
  return sum;
}

}  // namespace frontier_seg

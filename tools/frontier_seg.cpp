// frontier-seg: the command-line tool. Owns stderr (messages, progress bar) and maps
// frontier_seg::Error kinds to exit codes.
#include <CLI/CLI.hpp>
#include <malloc.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <iostream>
#include <thread>
#include <nlohmann/json.hpp>
#include <opencv2/core/utils/logger.hpp>

#include "common/memory.hpp"
#include "common/threads.hpp"
#include "demo/synthetic.hpp"
#include "frontier_seg/backbone.hpp"
#include "frontier_seg/error.hpp"
#include "frontier_seg/segmenter.hpp"
#include "io/bag/bag_reader.hpp"
#include "io/bag/bag_source.hpp"
#include "io/image_codec.hpp"
#include "io/image_convert.hpp"
#include "io/npy.hpp"
#include "metrics/eval_job.hpp"
#include "progress.hpp"
#include "temporal/comm.hpp"

namespace fs = std::filesystem;
using namespace frontier_seg;

namespace {

std::atomic<int> g_signal{0};
extern "C" void on_signal(int sig) { g_signal = sig; }

void install_signal_handlers() {
  struct sigaction sa{};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
}

struct Cli {
  bool quiet = false;
  ProgressBar* bar = nullptr;
  std::function<void()> end_line;  // ends a live status line of the caller's before a message
  Callbacks callbacks() {
    Callbacks cb;
    cb.log = [this](LogLevel l, const std::string& m) {
      if (l == LogLevel::Debug || (quiet && l == LogLevel::Info)) return;
      if (bar) bar->finish_line();
      if (end_line) end_line();
      std::fprintf(stderr, "frontier-seg: %s%s\n", l == LogLevel::Warning ? "warning: " : "", m.c_str());
    };
    cb.progress = [this](const std::string& stage, std::size_t done, std::size_t total) {
      if (bar) bar->update(stage, done, total);
    };
    cb.should_abort = [] { return g_signal.load() != 0; };
    return cb;
  }
};

void add_pipeline_options(CLI::App* c, SegmentJob& job) {
  auto& p = job.params;
  c->add_option("--preset", p.preset,
                "paper (the paper's method as written) | default (our measured best); options given explicitly win")
      ->capture_default_str();
  c->add_option("--backbone", job.backbone.name, "color | mobilenetv2 | dinov2")->capture_default_str();
  c->add_option("--weights", job.backbone.weights, "safetensors file or folder holding model.safetensors");
  c->add_option("--layer", job.backbone.layer, "backbone layer (-1: default)")->capture_default_str();
  c->add_option("--precision", job.backbone.precision, "auto (bf16 where the CPU has native bf16, else fp32) | fp32 | bf16")
      ->capture_default_str();
  c->add_option("--size", p.superpixels.size, "frames are resized to SIZE x SIZE")->capture_default_str();
  c->add_option("--region-size", p.superpixels.region_size, "SLICO region size, pixels")->capture_default_str();
  c->add_option("--window", p.window, "frames per local-clustering window")->capture_default_str();
  c->add_option("--k-local", p.k_local, "local k-means clusters per window")->capture_default_str();
  c->add_option("--k-global", p.k_global, "global k-means clusters")->capture_default_str();
  c->add_option("--seed", p.seed, "random seed")->capture_default_str();
  c->add_option("--threads", p.threads, "threads for BLAS/OpenMP/OpenCV (0: every CPU this process may use)")->capture_default_str();
  c->add_option("--overlap-stages", p.overlap_stages, "SLICO beside the backbone on its own core: -1 by backbone, 0 off, 1 on")
      ->capture_default_str();
  c->add_option("--n-init", p.n_init, "k-means restarts")->capture_default_str();
  c->add_option("--global-restarts", p.global_restarts, "global k-means restarts (0: --n-init; by preset)");
  c->add_option("--seeding-trials", p.seeding_trials, "k-means++ candidates per new centre, local and global stage (0: 2 + ln K, scikit-learn's)")
      ->capture_default_str();
  c->add_option("--weight-by-pixels", p.weight_by_pixels, "global k-means weights merged segments by pixel count: 0|1 (by preset)");
  c->add_option("--max-iter", p.max_iter, "k-means iterations")->capture_default_str();
  c->add_option("--register-weight", p.descriptors.register_weight, "weight of the register read-out (by preset)");
  c->add_option("--cls-weight", p.descriptors.cls_weight, "weight of the CLS / global token (by preset)");
  c->add_option("--l2-normalize", p.descriptors.l2_normalize, "-1 by backbone, 0 off, 1 on (by preset)");
  // One comma-separated value (a vector option would take the INPUT after it as more numbers).
  c->add_option_function<std::string>(
      "--layer-weights",
      [&p](const std::string& v) {
        p.descriptors.layer_weights.clear();
        std::stringstream ss(v);
        std::string tok;
        while (std::getline(ss, tok, ',')) {
          std::size_t used = 0;
          float w = 0;
          try {
            w = std::stof(tok, &used);
          } catch (const std::exception&) {
            used = 0;
          }
          if (used == 0 || used != tok.size()) throw CLI::ValidationError("--layer-weights", "'" + v + "' is not a comma-separated list of numbers");
          p.descriptors.layer_weights.push_back(w);
        }
      },
      "weight of each part of the backbone's features, comma-separated (mobilenetv2: features.6,13,17, e.g. 2,1,1; default equal)");
  c->add_flag("--per-frame", p.per_frame, "cluster each frame alone (non-temporal baseline)");
  c->add_option("--stride", job.stride, "keep every N-th input frame")->capture_default_str();
  c->add_option("--topic", job.topic, "bags: the image topic (default: the bag's only image topic)");
  c->add_option("--output-bag", job.output_bag, "also write labels and overlays as an MCAP bag (e.g. labels.mcap)");
  c->add_flag("--overlay", job.overlay, "also write overlay/<name>.jpg");
  c->add_flag("--skip-bad", job.skip_bad, "skip frames that do not decode (recorded in run.json)");
  c->add_flag("--keep-cache", job.keep_cache, "keep OUTDIR/cache after success");
  c->add_flag("--resume", job.resume, "continue an interrupted run from the windows cached in OUTDIR");
  c->add_flag("--online", job.online, "streaming mode: labels final 1 + --online-delay windows after each frame");
  c->add_option("--online-reservoir", job.online_params.reservoir, "online, update reservoir: recent merged segments the bank is refitted to")->capture_default_str();
  c->add_option("--online-novelty", job.online_params.novelty, "online: distance factor that starts a new cluster")->capture_default_str();
  c->add_option("--online-initial", job.online_params.initial_fraction, "online: share of K the first window may use")->capture_default_str();
  c->add_option("--online-delay", job.online_params.commit_delay, "online: windows a window's labels wait for (latency 1 + this)")->capture_default_str();
  c->add_option("--online-merges", job.online_params.merges,
                "online: a full bank merges up to N pairs of its closest clusters per window to give new terrain new ids (0: never)")
      ->capture_default_str();
  c->add_option("--online-seeding-trials", job.online_params.seeding_trials,
                "online: k-means++ candidates per new centre in the bank's own k-means (0: 2 + ln K, scikit-learn's)")
      ->capture_default_str();
  c->add_option("--online-update", job.online_params.update, "online: how centroids follow the stream: mean (running mean of all they took in) | reservoir (refit to recent segments)")->capture_default_str();
  c->add_option("--online-refit", job.online_params.refit_iterations, "online, update reservoir: Lloyd iterations over the reservoir per window")->capture_default_str();
  c->add_option("--video", job.video, "also write the overlay as a video (e.g. out.mp4)");
  c->add_flag("--side-by-side", job.side_by_side, "video frames show input | overlay");
  c->add_option("--fps", job.fps, "video frame rate (default: the input video's, else 10)");
}

// The preset's values for every option it governs that the command line did not give.
void apply_preset(const CLI::App* c, SegmentJob& job) {
  const PipelineParams base = preset_params(job.params.preset, job.backbone.name);
  PipelineParams& p = job.params;
  auto given = [c](const char* name) { return c->count(name) > 0; };
  if (!given("--l2-normalize")) p.descriptors.l2_normalize = base.descriptors.l2_normalize;
  if (!given("--register-weight")) p.descriptors.register_weight = base.descriptors.register_weight;
  if (!given("--cls-weight")) p.descriptors.cls_weight = base.descriptors.cls_weight;
  if (!given("--global-restarts")) p.global_restarts = base.global_restarts;
  if (!given("--weight-by-pixels")) p.weight_by_pixels = base.weight_by_pixels;
}

std::string joined_args(int argc, char** argv) {
  std::string s;
  for (int i = 0; i < argc; ++i) {
    if (i) s += ' ';
    s += argv[i];
  }
  return s;
}

void print_summary(const EvalResult& r, bool temporal, bool zeroshot) {
  std::printf("Evaluated %zu frames (%zu without ground truth skipped)\n\n", r.frames, r.missing.size());
  if (temporal) std::printf("%s\n", markdown_table(r.temporal, "Temporal (one mapping for the sequence)").c_str());
  if (zeroshot) std::printf("%s\n", markdown_table(r.zeroshot, "Zero-shot (one mapping per frame)").c_str());
  std::printf("metrics: %s\n", r.json_path.c_str());
}

int features_command(const std::string& image, const BackboneOptions& bo, int size, const std::string& out, int threads) {
  set_threads(threads);
  cv::Mat bgr;
  try {
    bgr = read_image(image, ImageRead::color);
  } catch (const cv::Exception&) {
  }
  if (bgr.empty()) throw Error(ErrorKind::Input, image, "cannot read or decode image");
  if (size > 0) bgr = resize_square(bgr, size);
  std::unique_ptr<Backbone> bb = make_backbone(bo);
  if (const std::string w = precision_warning(bo.precision); !w.empty()) std::fprintf(stderr, "frontier-seg: warning: %s\n", w.c_str());
  std::fprintf(stderr, "frontier-seg: backbone %s, precision %s, isa %s\n", bb->name().c_str(), bb->precision().c_str(),
               backbone_isa().c_str());
  if (bgr.cols < bb->min_input_size() || bgr.rows < bb->min_input_size())
    throw Error(ErrorKind::InvalidArgument, image, "image smaller than the backbone's minimum " + std::to_string(bb->min_input_size()));
  FeatureMap fm = bb->extract(view_of(bgr, PixelFormat::BGR8));
  // Token sequence in HF order: CLS, registers, patches (row-major); other backbones: the grid.
  std::vector<float> seq;
  const std::size_t D = static_cast<std::size_t>(fm.dim);
  if (bb->name() == "dinov2") {
    seq.insert(seq.end(), fm.cls.begin(), fm.cls.end());
    seq.insert(seq.end(), fm.registers.begin(), fm.registers.end());
  }
  seq.insert(seq.end(), fm.data.begin(), fm.data.end());
  write_npy(out, {seq.size() / D, D}, seq.data());
  std::fprintf(stderr, "frontier-seg: wrote %s [%zu, %zu] (grid %dx%d), peak RSS %.0f MiB\n", out.c_str(), seq.size() / D, D,
               fm.h, fm.w, peak_rss_mib());
  return 0;
}

int info_command(const std::string& path, bool as_json) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw Error(ErrorKind::Input, path, "bag does not exist");
  if (!bag::is_bag_path(path))
    throw Error(ErrorKind::Input, path, "not a bag (expected a .bag, .mcap or .db3 file, or a folder with metadata.yaml)");
  std::string format;
  const std::vector<BagTopicRow> rows = bag_topics(path, &format);
  if (as_json) {
    nlohmann::json j = {{"bag", path}, {"format", format}, {"topics", nlohmann::json::array()}};
    for (const auto& r : rows) {
      nlohmann::json t = {{"name", r.name}, {"type", r.type}, {"count", r.count}};
      if (r.image) t["first_image"] = {{"width", r.width}, {"height", r.height}, {"encoding", r.encoding}};
      j["topics"].push_back(t);
    }
    std::printf("%s\n", j.dump(2).c_str());
    return 0;
  }
  std::printf("bag: %s (%s), %zu topics\n", path.c_str(), format.c_str(), rows.size());
  std::size_t wn = 5, wt = 4;
  for (const auto& r : rows) wn = std::max(wn, r.name.size()), wt = std::max(wt, r.type.size());
  std::printf("%-*s  %-*s  %10s  %s\n", int(wn), "topic", int(wt), "type", "messages", "first image");
  for (const auto& r : rows) {
    std::string img;
    if (r.image) img = std::to_string(r.width) + "x" + std::to_string(r.height) + " " + r.encoding;
    std::printf("%-*s  %-*s  %10llu  %s\n", int(wn), r.name.c_str(), int(wt), r.type.c_str(), static_cast<unsigned long long>(r.count),
                img.c_str());
  }
  return 0;
}

}  // namespace

int run_main(int argc, char** argv);

// OpenMP waits passively by default: the launcher (tools/launcher.c) sets OMP_WAIT_POLICY before
// this executable, and libgomp with it, loads.

// Under mpirun/srun every rank runs this; a rank that fails ends the whole job (MPI_Abort) so
// that no rank waits forever in a collective for it.
int main(int argc, char** argv) {
  // Frames allocate and free buffers of several MB (feature maps, pooling and k-means scratch);
  // glibc serves them by mmap and returns them on free, so every frame faulted its pages in
  // again. Kept on the heap instead (160 CamVid frames, MobileNetV2, 1 thread, the same limits
  // set through GLIBC_TUNABLES, side by side): system time 1.7 -> 0.8 s; on 2 ranks, where both
  // page-fault at once, 3.4 -> 1.6 s and wall 13.8 -> 11.7 s; peak RSS +19 MiB (287 -> 306).
  ::mallopt(M_MMAP_THRESHOLD, 32 << 20);
  ::mallopt(M_TRIM_THRESHOLD, 1 << 30);
  comm_init(&argc, &argv);
  const int rc = run_main(argc, argv);
  if (rc != 0 && world().size() > 1) comm_abort(rc);
  comm_finalize();
  return rc;
}

// "rank 2: " in front of a distributed run's messages.
std::string rank_prefix() { return world().size() > 1 ? "rank " + std::to_string(world().rank()) + ": " : ""; }

int run_main(int argc, char** argv) {
  CLI::App app{"Frontier-Seg: temporally consistent unsupervised terrain segmentation of robot video"};
  // What a bug report from a robot needs besides the version: what the backbones dispatch to and
  // how many CPUs --threads 0 takes here (affinity and cgroup quota). The first line stays the version.
  app.set_version_flag("--version", [] {
    const int cores = available_cores();
    const unsigned machine = std::thread::hardware_concurrency();
    const std::string bf16 = native_bf16() ? "native" : bf16_available() ? "emulated (slow)" : "not available (runs fp32)";
    return std::string("frontier-seg ") + FS_VERSION + "\nbackbones: oneDNN ISA " + backbone_isa() + ", bf16 " + bf16 +
           ", --precision auto -> " + (native_bf16() ? "bf16" : "fp32") + "\nthreads: --threads 0 uses " + std::to_string(cores) +
           " CPU" + (cores == 1 ? "" : "s") + " (of the machine's " + std::to_string(machine) + ")\nmpi: " +
           (have_mpi() ? "built in (mpirun -np N frontier-seg segment ...)" : "not built in");
  });
  app.require_subcommand(1);
  Cli cli;

  SegmentJob seg;
  std::string seg_input;
  auto* c_seg = app.add_subcommand("segment", "segment a video, a folder of frames or a list file");
  c_seg->add_option("INPUT", seg.input, "video file, folder of frames, list file or bag (.bag, .mcap, .db3, rosbag2 folder)")->required();
  c_seg->add_option("-o,--output", seg.outdir, "output folder")->required();
  add_pipeline_options(c_seg, seg);
  c_seg->add_flag("-q,--quiet", cli.quiet, "no progress bar");

  SegmentJob demo;
  std::string demo_out;
  int demo_frames = 48;
  auto* c_demo = app.add_subcommand("demo", "render a synthetic off-road video, segment it and score it");
  c_demo->add_option("-o,--output", demo_out, "output folder")->required();
  c_demo->add_option("--frames", demo_frames, "frames to render")->capture_default_str();
  add_pipeline_options(c_demo, demo);
  c_demo->add_flag("-q,--quiet", cli.quiet, "no progress bar");

  SegmentJob st;
  st.online = true;
  st.params.window = 10;
  auto* c_stream = app.add_subcommand("stream", "online segmentation of a video, folder or camera (/dev/videoN), live");
  c_stream->add_option("INPUT", st.input, "video file, folder, list file, bag or camera device")->required();
  c_stream->add_option("-o,--output", st.outdir, "output folder (labels as they are produced)")->required();
  add_pipeline_options(c_stream, st);
  c_stream->add_flag("-q,--quiet", cli.quiet, "no live line, no summary (warnings and errors still print)");

  EvalJob ev;
  std::string ev_format = "auto", ev_mode = "both", ev_matching = "majority";
  auto* c_eval = app.add_subcommand("eval", "score a segment output against ground truth");
  c_eval->add_option("--pred", ev.pred_dir, "output folder of 'frontier-seg segment'")->required();
  c_eval->add_option("--gt", ev.gt_dir, "folder of annotations matched by file stem");
  c_eval->add_option("--format", ev_format, "auto | camvid | rugd | rellis | ycor | ids | color (auto: from the frame paths; camvid with --gt)")->capture_default_str();
  c_eval->add_option("--colormap", ev.colormap, "'id name R G B' file");
  c_eval->add_option("--void", ev.void_id, "void id for --format ids/color")->capture_default_str();
  c_eval->add_option("--mode", ev_mode, "temporal | zeroshot | both")->capture_default_str();
  c_eval->add_option("--matching", ev_matching, "majority | hungarian")->capture_default_str();
  c_eval->add_option("-o,--output", ev.out_json, "metrics.json path (default PRED/metrics.json)");
  c_eval->add_flag("--allow-missing", ev.allow_missing, "skip frames without ground truth");
  c_eval->add_flag("--report", ev.report, "also write report.html (sampled frames, tables, confusion)");

  std::string i_bag;
  bool i_json = false;
  auto* c_info = app.add_subcommand("info", "list a bag's topics: name, type, messages, first image's size and encoding");
  c_info->add_option("BAG", i_bag, "ROS 1 .bag, .mcap, .db3 or rosbag2 folder")->required();
  c_info->add_flag("--json", i_json, "print JSON instead of a table");

  std::string r_dir;
  auto* c_report = app.add_subcommand("report", "write report.html for an evaluated output folder");
  c_report->add_option("OUTDIR", r_dir, "folder holding metrics.json from 'frontier-seg eval'")->required();

  std::string f_image, f_out;
  BackboneOptions f_bo;
  int f_size = 0, f_threads = 0;
  auto* c_feat = app.add_subcommand("features", "export a backbone's features of one image as .npy");
  c_feat->add_option("IMAGE", f_image, "image file")->required();
  c_feat->add_option("--backbone", f_bo.name, "color | mobilenetv2 | dinov2")->capture_default_str();
  c_feat->add_option("--weights", f_bo.weights, "safetensors file or folder");
  c_feat->add_option("--size", f_size, "resize to N x N when the image differs (0: as is)");
  c_feat->add_option("--layer", f_bo.layer, "layer (-1: default)")->capture_default_str();
  c_feat->add_option("--precision", f_bo.precision, "auto | fp32 | bf16")->capture_default_str();
  c_feat->add_option("--threads", f_threads, "threads (0: every CPU this process may use)");
  c_feat->add_option("-o,--output", f_out, "output .npy")->required();

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  try {
    if (c_seg->parsed()) apply_preset(c_seg, seg);
    if (c_demo->parsed()) apply_preset(c_demo, demo);
    if (c_stream->parsed()) apply_preset(c_stream, st);
  } catch (const Error& e) {
    std::fprintf(stderr, "frontier-seg: error: %s\n", e.what());
    return static_cast<int>(e.kind());
  }
  install_signal_handlers();
  // Our own messages name the file and the problem; OpenCV's and FFmpeg's probing chatter only
  // confuses them.
  cv::utils::logging::setLogLevel(cv::utils::logging::LOG_LEVEL_SILENT);
  ::setenv("OPENCV_FFMPEG_LOGLEVEL", "-8", 0);
  if (world().rank() > 0) cli.quiet = true;  // one progress bar and summary: rank 0's
  ProgressBar bar(!cli.quiet);
  cli.bar = &bar;
  try {
    if (c_seg->parsed()) {
      seg.command_line = joined_args(argc, argv);
      SegmentSummary s = run_segment(seg, cli.callbacks());
      bar.finish_line();
      if (!cli.quiet)
        std::fprintf(stderr, "frontier-seg: %zu frames, %d clusters, %.1f s -> %s\n", s.frames, s.clusters, s.seconds,
                     seg.outdir.c_str());
      return 0;
    }
    if (c_stream->parsed()) {
      st.command_line = joined_args(argc, argv);
      st.online = true;
      // A live line: frames, throughput and the latency from reading a frame to its labels on disk.
      // Into a log (stderr not a terminal: a service's journal, a file) a line of its own every
      // 10 s instead: a day at 10 Hz would otherwise write ~900k carriage-return updates.
      auto start = std::chrono::steady_clock::now();
      const bool tty = ::isatty(2) != 0;
      double next_log = 10;
      std::size_t written = 0;
      double last_latency = 0;
      bool live = false;  // the live line is on screen, unended
      st.on_frame_written = [&](std::size_t, double latency) {
        ++written;
        last_latency = latency;
        if (cli.quiet) return;
        const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        if (!tty && el < next_log) return;
        std::fprintf(stderr, tty ? "\rstream: %zu frames labelled, %.1f fps, latency %.2f s   " : "stream: %zu frames labelled, %.1f fps, latency %.2f s\n",
                     written, written / std::max(el, 1e-9), latency);
        std::fflush(stderr);
        live = tty;
        next_log = el + 10;
      };
      Cli quiet_cli;
      quiet_cli.quiet = true;
      quiet_cli.end_line = [&live] {  // a warning (a skipped frame), the error, the summary: lines of their own
        if (live) std::fprintf(stderr, "\n");
        live = false;
      };
      SegmentSummary s;
      try {
        s = run_segment(st, quiet_cli.callbacks());
      } catch (const Error&) {
        quiet_cli.end_line();
        throw;
      }
      quiet_cli.end_line();
      if (!cli.quiet)
        std::fprintf(stderr, "frontier-seg: %zu frames, %d clusters, %.1f s, last latency %.2f s -> %s\n", s.frames, s.clusters,
                     s.seconds, last_latency, st.outdir.c_str());
      return 0;
    }
    if (c_demo->parsed()) {
      demo.command_line = joined_args(argc, argv);
      const std::string data = (fs::path(demo_out) / "demo-input").string();
      if (!cli.quiet) std::fprintf(stderr, "frontier-seg: rendering %d synthetic frames into %s\n", demo_frames, data.c_str());
      DemoVideo v = render_demo_video(data, demo_frames, 480, 360, 7);
      demo.input = v.frames_dir;
      demo.outdir = demo_out;
      demo.overlay = true;
      SegmentSummary s = run_segment(demo, cli.callbacks());
      bar.finish_line();
      EvalJob dj;
      dj.pred_dir = demo_out;
      dj.gt_dir = v.gt_dir;
      dj.format = GtFormat::Ids;
      dj.colormap = v.colormap;
      dj.report = true;
      EvalResult r = run_eval(dj);
      std::printf("Segmented %zu frames in %.1f s (%.1f frames/s) into %d clusters: %s/labels, %s/overlay\n", s.frames,
                  s.seconds, s.frames / std::max(s.seconds, 1e-9), s.clusters, demo_out.c_str(), demo_out.c_str());
      print_summary(r, true, true);
      std::printf("report: %s\n", r.report_path.c_str());
      return 0;
    }
    if (c_eval->parsed()) {
      ev.format = parse_gt_format(ev_format);
      if (ev_mode != "temporal" && ev_mode != "zeroshot" && ev_mode != "both")
        throw Error(ErrorKind::InvalidArgument, "", "--mode must be temporal, zeroshot or both");
      ev.temporal = ev_mode != "zeroshot";
      ev.zeroshot = ev_mode != "temporal";
      if (ev_matching == "majority") ev.matching = Matching::Majority;
      else if (ev_matching == "hungarian") ev.matching = Matching::Hungarian;
      else throw Error(ErrorKind::InvalidArgument, "", "--matching must be majority or hungarian");
      EvalResult r = run_eval(ev);
      for (const auto& m : r.missing) std::fprintf(stderr, "frontier-seg: warning: no ground truth for %s\n", m.c_str());
      print_summary(r, ev.temporal, ev.zeroshot);
      if (!r.report_path.empty()) std::printf("report: %s\n", r.report_path.c_str());
      return 0;
    }
    if (c_report->parsed()) {
      EvalResult r = run_report(r_dir);
      std::printf("report: %s\n", r.report_path.c_str());
      return 0;
    }
    if (c_feat->parsed()) return features_command(f_image, f_bo, f_size, f_out, f_threads);
    if (c_info->parsed()) return info_command(i_bag, i_json);
  } catch (const Error& e) {
    bar.finish_line();
    if (e.kind() == ErrorKind::Interrupted) {
      std::fprintf(stderr, "frontier-seg: %s%s\n", rank_prefix().c_str(), e.what());
      return 130;
    }
    std::fprintf(stderr, "frontier-seg: error: %s%s\n", rank_prefix().c_str(), e.what());
    return static_cast<int>(e.kind());
  } catch (const cv::Exception& e) {
    bar.finish_line();
    std::fprintf(stderr, "frontier-seg: error: %sOpenCV: %s\n", rank_prefix().c_str(), e.what());
    return 1;
  } catch (const std::exception& e) {
    bar.finish_line();
    std::fprintf(stderr, "frontier-seg: error: %s%s\n", rank_prefix().c_str(), e.what());
    return 1;
  }
  return 0;
}

#include "frontier_seg/segmenter.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <map>
#include <filesystem>
#include <functional>
#include <opencv2/imgproc.hpp>

#include <omp.h>

#include <mutex>

#include "common/stage_worker.hpp"
#include "common/threads.hpp"
#include "descriptors/pooling.hpp"
#include "descriptors/region_descriptor.hpp"
#include "frontier_seg/error.hpp"
#include "frontier_seg/kmeans.hpp"
#include "io/atomic_file.hpp"
#include "io/image_convert.hpp"
#include "io/label_io.hpp"
#include "superpixels/slic.hpp"
#include "temporal/comm.hpp"
#include "temporal/global_kmeans.hpp"
#include "temporal/window.hpp"

namespace fs = std::filesystem;

namespace frontier_seg {

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// Seeds of the individual k-means runs, derived from the user's seed so that windows and the
// global stage draw independent but reproducible streams.
std::uint64_t window_seed(std::uint64_t seed, std::uint64_t w) { return seed * 0x9E3779B97F4A7C15ull + 2 * w + 1; }
std::uint64_t global_seed(std::uint64_t seed) { return seed * 0x9E3779B97F4A7C15ull; }

}  // namespace

void validate(const PipelineParams& p) {
  auto bad = [](const std::string& what) { throw Error(ErrorKind::InvalidArgument, "", what); };
  if (p.superpixels.size <= 0) bad("--size must be > 0");
  if (p.superpixels.region_size <= 0) bad("--region-size must be > 0");
  if (p.superpixels.region_size > p.superpixels.size) bad("--region-size must not exceed --size");
  if (static_cast<long long>(p.superpixels.size) * p.superpixels.size /
          (static_cast<long long>(p.superpixels.region_size) * p.superpixels.region_size) > 60000)
    bad("--region-size too small for --size: more than 60000 superpixels per frame");
  if (p.superpixels.iterations <= 0) bad("SLICO iterations must be > 0");
  if (p.superpixels.blur_sigma < 0) bad("blur sigma must be >= 0");
  if (p.window <= 0) bad("--window must be > 0");
  if (p.k_local <= 0) bad("--k-local must be > 0");
  if (p.k_global <= 0) bad("--k-global must be > 0");
  if (p.k_global > 65535 || p.k_local > 65535) bad("K must be <= 65535 (labels are 16-bit)");
  if (p.n_init <= 0) bad("k-means restarts must be > 0");
  if (p.max_iter <= 0) bad("k-means iterations must be > 0");
  if (p.global_restarts < 0) bad("--global-restarts must be >= 0");
  if (p.seeding_trials < 0 || p.seeding_trials > kMaxSeedingTrials) bad("--seeding-trials must be 0.." + std::to_string(kMaxSeedingTrials));
  if (p.preset != "paper" && p.preset != "default") bad("--preset must be paper or default");
  if (p.threads < 0) bad("--threads must be >= 0");
  if (p.overlap_stages < -1 || p.overlap_stages > 1) bad("--overlap-stages must be -1, 0 or 1");
  const auto& d = p.descriptors;
  if (d.register_weight < 0 || d.cls_weight < 0 || d.register_weight + d.cls_weight > 1)
    bad("descriptor weights must be >= 0 and sum to at most 1");
  for (float w : d.layer_weights)
    if (!(w >= 0 && std::isfinite(w))) bad("--layer-weights must be finite and >= 0");
  if (!d.layer_weights.empty() && std::all_of(d.layer_weights.begin(), d.layer_weights.end(), [](float w) { return w == 0; }))
    bad("--layer-weights must not all be 0");
}

struct Segmenter::Impl {
  PipelineParams p;
  Backbone& bb;
  std::string cache;
  Callbacks cb;
  bool normalize;
  std::vector<float> channel_scale;  // DescriptorParams::layer_weights per channel (empty: 1 each)
  StageTimes t;
  // Current window.
  std::vector<FrameRecord> cur;
  std::vector<float> cur_pooled;                 // raw pooled rows of every superpixel
  std::vector<std::vector<float>> cur_cls, cur_reg;
  int dim = 0;
  // Finished windows (descriptors are dropped after the global stage).
  std::vector<WindowResult> windows;
  int next_window = 0;
  // Online mode keeps the superpixel maps of unpainted frames in memory instead of the cache.
  bool memory_sp = false;
  std::map<std::uint64_t, cv::Mat> sp_mem;
  std::mutex paint_mu;  // sp_mem and t.paint, for paint() on several threads
  struct GridShape {
    int h = 0, w = 0, extent_w = 0, extent_h = 0;
    bool operator==(const GridShape& o) const { return h == o.h && w == o.w && extent_w == o.extent_w && extent_h == o.extent_h; }
  };
  GridShape last_grid;                   // feature grid of the previous frame
  std::unique_ptr<StageWorker> worker;  // runs SLICO beside the backbone (PipelineParams::overlap_stages)
  std::size_t n_frames = 0;
  bool finished = false;
  // After finish(): per frame its window/frame position and first global segment.
  std::vector<std::pair<std::size_t, std::size_t>> where;
  std::vector<std::size_t> frame_seg_offset;
  std::vector<std::int32_t> seg_cluster;
  int n_clusters = 0;
  std::vector<std::uint64_t> sizes;
  Comm local_comm;
  Comm* comm = &local_comm;
  std::size_t first_frame = 0;  // sharded: this rank's frames start here
  std::uint64_t bytes_per_iteration = 0;

  Impl(const PipelineParams& params, Backbone& backbone, const std::string& dir, Callbacks c)
      : p(params), bb(backbone), cache(dir), cb(std::move(c)) {
    normalize = p.descriptors.l2_normalize < 0 ? bb.name() != "color" : p.descriptors.l2_normalize != 0;
    const std::vector<float>& lw = p.descriptors.layer_weights;
    if (!lw.empty()) {
      const std::vector<int> blocks = bb.feature_blocks();
      if (lw.size() != blocks.size())
        throw Error(ErrorKind::InvalidArgument, "",
                    "--layer-weights has " + std::to_string(lw.size()) + " value" + (lw.size() == 1 ? "" : "s") + "; the " + bb.name() +
                        " backbone's features have " + std::to_string(blocks.size()) + " part" + (blocks.size() == 1 ? "" : "s"));
      for (std::size_t b = 0; b < blocks.size(); ++b) channel_scale.insert(channel_scale.end(), static_cast<std::size_t>(blocks[b]), lw[b]);
    }
    no_dynamic_teams();  // a library user's OMP_DYNAMIC=true would give wrong features and distances
  }

  void log(LogLevel l, const std::string& m) const {
    if (cb.log) cb.log(l, m);
  }
  void check_abort() const {
    if (cb.should_abort && cb.should_abort())
      throw Error(ErrorKind::Interrupted, "", "interrupted");
  }
  std::string sp_path(std::uint64_t index) const { return cache + "/sp/" + std::to_string(index) + ".png"; }
  std::string window_path(int w) const {
    char name[64];
    std::snprintf(name, sizeof name, "/windows/window_%06d.bin", w);
    return cache + name;
  }

  std::vector<std::pair<std::string, std::string>> resume(int wi) {
    if (p.per_frame || !cur.empty() || deferred || wi != next_window) return {};
    const std::string path = window_path(wi);
    std::error_code ec;
    if (!fs::exists(path, ec)) return {};
    WindowResult w = deserialize_window(read_file(path), path);
    if (w.window != wi || w.frames.empty() || w.frames.front().index != n_frames) return {};
    for (const auto& f : w.frames)
      if (!fs::exists(sp_path(f.index), ec)) return {};
    if (dim == 0) dim = w.dim;
    if (w.dim != dim) throw Error(ErrorKind::Input, path, "cached window has descriptors of another dimension");
    std::vector<std::pair<std::string, std::string>> inputs;
    for (const auto& f : w.frames) inputs.emplace_back(f.input, f.name);
    n_frames += w.frames.size();
    windows.push_back(std::move(w));
    ++next_window;
    return inputs;
  }

  KMeansResult cluster(std::size_t n, const float* x, int k, std::uint64_t seed, const std::string& what,
                       int restarts = 0, const float* weights = nullptr) const {
    KMeansParams kp;
    kp.k = k;
    kp.n_init = restarts > 0 ? restarts : p.n_init;
    kp.max_iter = p.max_iter;
    kp.seeding_trials = p.seeding_trials;
    kp.seed = seed;
    KMeansResult r = kmeans(n, static_cast<std::size_t>(dim), x, kp, weights);
    if (r.k_capped)
      log(LogLevel::Warning, what + ": K=" + std::to_string(k) + " exceeds the " + std::to_string(n) +
                                 " descriptors; using K=" + std::to_string(r.k));
    return r;
  }

  // Final descriptors of the rows [row0, row0+n) of `pooled` belonging to window frame f.
  void finalize_frame(std::size_t f, std::size_t n, const float* pooled, float* out) const {
    GlobalTokens tok;
    if (!cur_cls[f].empty()) tok.cls = cur_cls[f].data();
    if (!cur_reg[f].empty()) {
      tok.registers = cur_reg[f].data();
      tok.n_registers = static_cast<int>(cur_reg[f].size() / static_cast<std::size_t>(dim));
    }
    finalize_descriptors(n, dim, pooled, tok, p.descriptors, normalize, out, channel_scale.empty() ? nullptr : channel_scale.data());
  }

  // A frame with its superpixels, features and pooling weights, before the pooling itself.
  struct Staged {
    FrameRecord rec;
    FeatureMap fm;
    SegmentWeights sw;  // its n_segments: the frame's superpixels
  };

  // The per-frame stage of frame `index`: superpixels (spilled to the cache by index), features
  // and the pooled rows of every superpixel.
  FrameFeatures compute(const ImageView& view, std::uint64_t index, const std::string& input, const std::string& name) {
    Staged st = stage(view, index, input, name, {});
    const auto t0 = Clock::now();
    FrameFeatures ff = pool(std::move(st));
    t.pooling += since(t0);
    return ff;
  }

  bool overlapped() const {
    return current_threads() >= 2 && (p.overlap_stages == 1 || (p.overlap_stages < 0 && bb.overlaps_superpixels()));
  }

  // Superpixels and features of a frame and its pooling weights. With stage overlap SLICO (and
  // the weights) run on the helper thread beside the backbone, after `before` (a job of the
  // previous frame's, see add_pipelined), which runs there first.
  Staged stage(const ImageView& view, std::uint64_t index, const std::string& input, const std::string& name,
               const std::function<void()>& before) {
    check_abort();
    auto t0 = Clock::now();
    cv::Mat bgr = to_bgr_mat(view);
    Staged st;
    FrameRecord& rec = st.rec;
    rec.input = input;
    rec.name = name;
    rec.index = index;
    rec.width = bgr.cols;
    rec.height = bgr.rows;
    cv::Mat work = resize_square(bgr, p.superpixels.size);
    t.decode += since(t0);

    Superpixels sp;
    double sp_seconds = 0, pool_seconds = 0;
    auto superpixels = [&] {
      const auto ts = Clock::now();
      sp = compute_superpixels(work, p.superpixels);
      if (sp.count > 65535) throw Error(ErrorKind::InvalidArgument, "", "more than 65535 superpixels in a frame; raise --region-size");
      cv::Mat sp16;
      sp.labels.convertTo(sp16, CV_16U);
      if (memory_sp) {
        sp_mem[rec.index] = sp16;
      } else {
        fs::create_directories(cache + "/sp");
        write_label_png(sp_path(rec.index), sp16);
      }
      sp_seconds = since(ts);
    };
    auto features = [&] {
      const auto ts = Clock::now();
      st.fm = bb.extract(view_of(work, PixelFormat::BGR8));
      t.features += since(ts);
    };
    const int threads = current_threads();
    const bool overlap = overlapped();
    // The pixel-to-grid pooling weights depend only on the superpixels and the feature grid, which
    // is the same for every frame of a run: with the grid of the previous frame they are computed
    // beside the backbone too (and recomputed below should this frame's grid differ).
    const GridShape guess = last_grid;
    const bool early_weights = overlap && guess.h > 0;
    if (overlap) {
      if (!worker) worker = std::make_unique<StageWorker>();
      worker->submit([&] {
        omp_set_num_threads(1);
        if (before) before();
        superpixels();
        if (!early_weights) return;
        const auto ts = Clock::now();
        st.sw = segment_grid_weights(work.rows, work.cols, sp.labels.ptr<std::int32_t>(), sp.count, guess.h, guess.w, guess.extent_w,
                                     guess.extent_h);
        pool_seconds = since(ts);
      });
      try {
        ThreadShare share(threads - 1);
        features();
      } catch (...) {
        try {  // the job reads this frame's locals: let it finish; the backbone's error wins
          worker->wait();
        } catch (...) {
        }
        throw;
      }
      worker->wait();
    } else {
      if (before) before();
      superpixels();
      features();
    }
    t.superpixels += sp_seconds;
    const FeatureMap& fm = st.fm;
    CV_Assert(fm.dim > 0 && fm.h > 0 && fm.w > 0 && fm.data.size() == static_cast<std::size_t>(fm.h) * fm.w * fm.dim);

    t0 = Clock::now();
    const GridShape grid{fm.h, fm.w, fm.extent_w, fm.extent_h};
    if (!early_weights || !(grid == guess))
      st.sw = segment_grid_weights(work.rows, work.cols, sp.labels.ptr<std::int32_t>(), sp.count, fm.h, fm.w, fm.extent_w, fm.extent_h);
    last_grid = grid;
    rec.sp_pixels = st.sw.pixels;
    t.pooling += since(t0) + pool_seconds;
    return st;
  }

  // The pooled rows of a staged frame (any thread: it reads only the frame).
  static FrameFeatures pool(Staged&& st) {
    FrameFeatures ff;
    ff.dim = st.fm.dim;
    ff.pooled.resize(static_cast<std::size_t>(st.sw.n_segments) * static_cast<std::size_t>(ff.dim));
    pool_features(st.sw, ff.dim, st.fm.data.data(), ff.pooled.data());
    ff.rec = std::move(st.rec);
    ff.cls = std::move(st.fm.cls);
    ff.registers = std::move(st.fm.registers);
    return ff;
  }

  // Offline with stage overlap, a frame's pooling runs on the helper thread beside the next
  // frame's backbone, before that frame's SLICO, and the frame is appended then (or when the
  // run's frames end): the backbone, the critical path at 1 thread (27 ms a frame against SLICO's
  // 17), no longer waits for it. Online adds stay synchronous (a frame is final one window later).
  std::unique_ptr<Staged> deferred;
  void add_pipelined(const ImageView& view, const std::string& input, const std::string& name) {
    std::unique_ptr<Staged> prev = std::move(deferred);
    FrameFeatures prev_ff;
    double prev_s = 0;
    auto before = [&] {
      if (!prev) return;
      const auto ts = Clock::now();
      prev_ff = pool(std::move(*prev));
      prev_s = since(ts);
    };
    Staged st = stage(view, n_frames + (prev ? 1 : 0), input, name, before);
    t.pooling += prev_s;
    if (prev) append_own(std::move(prev_ff));
    deferred = std::make_unique<Staged>(std::move(st));
  }
  // Appends the deferred frame, if any (before anything else is appended).
  void flush_deferred() {
    if (!deferred) return;
    std::unique_ptr<Staged> st = std::move(deferred);
    const auto t0 = Clock::now();
    FrameFeatures ff = pool(std::move(*st));
    t.pooling += since(t0);
    append_own(std::move(ff));
  }
  // append() with the frame's own input as the source its errors name (a copy: append moves it).
  void append_own(FrameFeatures&& ff) {
    const std::string source = ff.rec.input;
    append(std::move(ff), source);
  }

  // Adds a computed frame (here or on another rank) as the next frame of the current window.
  void append(FrameFeatures&& ff, const std::string& source) {
    if (ff.rec.index != n_frames)
      throw Error(ErrorKind::Input, source, "frame " + std::to_string(ff.rec.index) + " arrived where frame " + std::to_string(n_frames) + " was expected");
    if (dim == 0) dim = ff.dim;
    if (ff.dim != dim) throw Error(ErrorKind::Input, source, "frame features of another dimension");
    // Room for the window's frames at this frame's size (+25 %) once, not a doubling vector's
    // copies of everything stored so far into fresh pages; the capacity stays for the next window.
    // With serialize()'s exact size, a 40-frame MobileNetV2 run: peak RSS 263 -> 235 MB, page
    // faults 48.3k -> 42.6k, 3.25 -> 3.09 s (5 alternating pairs); 160 frames 323 -> 296 MB.
    if (cur.empty() && !p.per_frame) cur_pooled.reserve(static_cast<std::size_t>(p.window) * ff.pooled.size() / 4 * 5);
    cur_pooled.insert(cur_pooled.end(), ff.pooled.begin(), ff.pooled.end());
    cur_cls.push_back(std::move(ff.cls));
    cur_reg.push_back(std::move(ff.registers));
    cur.push_back(std::move(ff.rec));
    ++n_frames;
    if (p.per_frame || cur.size() == static_cast<std::size_t>(p.window)) close_window();
  }

  void add(const ImageView& view, const std::string& input, const std::string& name) {
    if (!memory_sp && overlapped()) {
      add_pipelined(view, input, name);
    } else {
      flush_deferred();  // the thread count fell under 2 mid-run: the waiting frame goes first
      append(compute(view, n_frames, input, name), input);
    }
  }

  void close_window() {
    if (cur.empty()) return;
    auto t0 = Clock::now();
    const std::size_t d = static_cast<std::size_t>(dim);
    std::size_t n = 0;
    std::vector<std::size_t> off;
    for (const auto& f : cur) {
      off.push_back(n);
      n += f.sp_pixels.size();
    }
    std::vector<float> x(n * d);
    for (std::size_t f = 0; f < cur.size(); ++f)
      finalize_frame(f, cur[f].sp_pixels.size(), cur_pooled.data() + off[f] * d, x.data() + off[f] * d);
    WindowResult w;
    w.window = next_window++;
    w.dim = dim;
    if (p.per_frame) {
      // The non-temporal baseline: every superpixel is its own segment, clustered within its frame.
      KMeansResult km = cluster(n, x.data(), p.k_global, window_seed(p.seed, cur[0].index),
                                "frame " + std::to_string(cur[0].index));
      FrameRecord& f = cur[0];
      f.n_segments = static_cast<int>(n);
      f.sp_segment.resize(n);
      for (std::size_t i = 0; i < n; ++i) f.sp_segment[i] = static_cast<std::int32_t>(i);
      w.local_k = km.k;
      w.seg_pixels = f.sp_pixels;
      w.seg_label = km.labels;
      w.descriptors = std::move(x);
    } else {
      KMeansResult km = cluster(n, x.data(), p.k_local, window_seed(p.seed, static_cast<std::uint64_t>(w.window)),
                                "window " + std::to_string(w.window));
      w.local_k = km.k;
      std::size_t total = 0;
      for (std::size_t f = 0; f < cur.size(); ++f) {
        FrameRecord& rec = cur[f];
        const std::size_t m = rec.sp_pixels.size();
        // Superpixels of this frame that share a local label become one merged segment.
        std::vector<std::int32_t> seg_of_label(static_cast<std::size_t>(km.k), -1);
        rec.sp_segment.resize(m);
        int segs = 0;
        for (std::size_t i = 0; i < m; ++i) {
          std::int32_t& s = seg_of_label[static_cast<std::size_t>(km.labels[off[f] + i])];
          if (s < 0) s = segs++;
          rec.sp_segment[i] = s;
        }
        rec.n_segments = segs;
        total += static_cast<std::size_t>(segs);
      }
      w.descriptors.reserve(total * d);
      w.seg_pixels.reserve(total);
      for (std::size_t f = 0; f < cur.size(); ++f) {
        FrameRecord& rec = cur[f];
        const std::size_t m = rec.sp_pixels.size();
        const int segs = rec.n_segments;
        std::vector<float> merged(static_cast<std::size_t>(segs) * d);
        merge_pooled(m, dim, cur_pooled.data() + off[f] * d, rec.sp_pixels.data(), rec.sp_segment.data(), segs,
                     merged.data());
        finalize_frame(f, static_cast<std::size_t>(segs), merged.data(), merged.data());
        w.descriptors.insert(w.descriptors.end(), merged.begin(), merged.end());
        std::vector<std::uint32_t> px(static_cast<std::size_t>(segs), 0);
        for (std::size_t i = 0; i < m; ++i) px[static_cast<std::size_t>(rec.sp_segment[i])] += rec.sp_pixels[i];
        w.seg_pixels.insert(w.seg_pixels.end(), px.begin(), px.end());
      }
    }
    w.frames = std::move(cur);
    cur.clear();
    cur_pooled.clear();
    cur_cls.clear();
    cur_reg.clear();
    t.local_clustering += since(t0);
    if (!p.per_frame && !memory_sp) {
      fs::create_directories(cache + "/windows");
      const std::string bytes = serialize(w);
      write_file_atomic(window_path(w.window), bytes.data(), bytes.size());
    }
    windows.push_back(std::move(w));
  }

  void finish() {
    if (finished) throw Error(ErrorKind::InvalidArgument, "", "Segmenter::finish() called twice");
    flush_deferred();
    if (n_frames == first_frame && comm->size() == 1) throw Error(ErrorKind::InvalidArgument, "", "no frames were added");
    check_abort();
    close_window();
    if (comm->size() > 1) {  // a rank without frames learns the dimension from the others
      double dd = dim;
      comm->max(&dd, 1);
      dim = static_cast<int>(dd);
    }
    auto t0 = Clock::now();
    std::size_t total = 0;
    for (const auto& w : windows) total += w.segments();
    seg_cluster.assign(total, 0);
    if (p.per_frame) {
      std::size_t o = 0;
      for (const auto& w : windows) {
        std::copy(w.seg_label.begin(), w.seg_label.end(), seg_cluster.begin() + static_cast<std::ptrdiff_t>(o));
        o += w.segments();
      }
    } else {
      if (cb.progress) cb.progress("global", 0, 1);
      const std::size_t d = static_cast<std::size_t>(dim);
      std::vector<float> x(total * d);
      std::size_t o = 0;
      for (auto& w : windows) {
        std::copy(w.descriptors.begin(), w.descriptors.end(), x.begin() + static_cast<std::ptrdiff_t>(o * d));
        o += w.segments();
        // Each window's store goes as soon as it is copied: the run's peak holds the descriptors
        // once, not twice (nothing after the reduce reads them; the cache has them on disk).
        std::vector<float>().swap(w.descriptors);
      }
      std::vector<std::uint32_t> wpx;
      if (p.weight_by_pixels)
        for (const auto& w : windows) wpx.insert(wpx.end(), w.seg_pixels.begin(), w.seg_pixels.end());
      KMeansParams kp;
      kp.k = p.k_global;
      kp.n_init = p.global_restarts > 0 ? p.global_restarts : p.n_init;
      kp.max_iter = p.max_iter;
      kp.seeding_trials = p.seeding_trials;
      kp.seed = global_seed(p.seed);
      GlobalKMeans km = global_kmeans(*comm, total, d, x.data(), p.weight_by_pixels ? wpx.data() : nullptr, kp);
      if (km.k_capped)
        log(LogLevel::Warning, "global clustering: K=" + std::to_string(p.k_global) + " exceeds the " + std::to_string(km.n) +
                                   " descriptors; using K=" + std::to_string(km.k));
      bytes_per_iteration = km.bytes_per_iteration;
      seg_cluster = km.labels;
      if (cb.progress) cb.progress("global", 1, 1);
    }
    double nc = 0;
    for (auto c : seg_cluster) nc = std::max(nc, static_cast<double>(c + 1));
    comm->max(&nc, 1);
    n_clusters = static_cast<int>(nc);
    sizes.assign(static_cast<std::size_t>(n_clusters), 0);
    std::size_t o = 0;
    for (std::size_t wi = 0; wi < windows.size(); ++wi) {
      WindowResult& w = windows[wi];
      for (std::size_t s = 0; s < w.segments(); ++s) sizes[static_cast<std::size_t>(seg_cluster[o + s])] += w.seg_pixels[s];
      std::size_t fo = o;
      for (std::size_t f = 0; f < w.frames.size(); ++f) {
        where.emplace_back(wi, f);
        frame_seg_offset.push_back(fo);
        fo += static_cast<std::size_t>(w.frames[f].n_segments);
      }
      o += w.segments();
      std::vector<float>().swap(w.descriptors);  // the reduce is done (per-frame runs kept them until here)
    }
    if (comm->size() > 1) {
      std::vector<Int128> all(sizes.begin(), sizes.end());
      comm->sum(all.data(), all.size());
      for (std::size_t c = 0; c < sizes.size(); ++c) sizes[c] = static_cast<std::uint64_t>(all[c]);
    }
    t.global_clustering += since(t0);
    finished = true;
  }

  const FrameRecord& record(std::size_t i, std::int32_t const** segment_cluster) const {
    if (!finished) throw Error(ErrorKind::InvalidArgument, "", "labels() before finish()");
    if (i < first_frame) throw Error(ErrorKind::InvalidArgument, "", "frame index out of range");
    i -= first_frame;
    if (i >= where.size()) throw Error(ErrorKind::InvalidArgument, "", "frame index out of range");
    *segment_cluster = seg_cluster.data() + frame_seg_offset[i];
    return windows[where[i].first].frames[where[i].second];
  }
  Segmenter::PaintTable paint_table(std::size_t i) const {
    const std::int32_t* segment_cluster = nullptr;
    const FrameRecord& rec = record(i, &segment_cluster);
    return table_of(rec, segment_cluster);
  }
  static Segmenter::PaintTable table_of(const FrameRecord& rec, const std::int32_t* segment_cluster) {
    Segmenter::PaintTable t;
    t.index = rec.index;
    t.width = rec.width;
    t.height = rec.height;
    t.lut.resize(rec.sp_segment.size());
    for (std::size_t s = 0; s < t.lut.size(); ++s)
      t.lut[s] = static_cast<std::uint16_t>(segment_cluster[static_cast<std::size_t>(rec.sp_segment[s])]);
    return t;
  }
  LabelMap labels(std::size_t i) { return paint(paint_table(i)); }
  LabelMap paint(const FrameRecord& rec, const std::int32_t* segment_cluster) { return paint(table_of(rec, segment_cluster)); }

  // Labels of one frame at its original resolution: superpixel -> (merged segment ->) cluster.
  LabelMap paint(const Segmenter::PaintTable& table) {
    auto t0 = Clock::now();
    cv::Mat sp;
    {
      std::lock_guard<std::mutex> lock(paint_mu);  // labels() is const: callers may paint frames on several threads
      auto mem = sp_mem.find(table.index);
      if (mem != sp_mem.end()) {
        sp = mem->second;
        sp_mem.erase(mem);  // painted once: online frames are final when emitted
      }
    }
    if (sp.empty()) sp = read_label_png(sp_path(table.index));
    const std::vector<std::uint16_t>& lut = table.lut;
    cv::Mat lab(sp.size(), CV_16U);
    for (int y = 0; y < sp.rows; ++y) {
      const std::uint16_t* a = sp.ptr<std::uint16_t>(y);
      std::uint16_t* b = lab.ptr<std::uint16_t>(y);
      for (int x = 0; x < sp.cols; ++x) {
        if (a[x] >= lut.size()) throw Error(ErrorKind::Input, sp_path(table.index), "superpixel cache does not match this run");
        b[x] = lut[a[x]];
      }
    }
    cv::Mat full;
    if (lab.cols == table.width && lab.rows == table.height) full = lab;
    else cv::resize(lab, full, cv::Size(table.width, table.height), 0, 0, cv::INTER_NEAREST_EXACT);
    LabelMap out;
    out.width = full.cols;
    out.height = full.rows;
    out.labels.resize(static_cast<std::size_t>(full.cols) * full.rows);
    for (int y = 0; y < full.rows; ++y)
      std::copy(full.ptr<std::uint16_t>(y), full.ptr<std::uint16_t>(y) + full.cols,
                out.labels.begin() + static_cast<std::ptrdiff_t>(y) * full.cols);
    std::lock_guard<std::mutex> lock(paint_mu);
    t.paint += since(t0);
    return out;
  }

};

Segmenter::Segmenter(const PipelineParams& params, Backbone& backbone, const std::string& cache_dir, Callbacks callbacks) {
  validate(params);
  impl_ = std::make_unique<Impl>(params, backbone, cache_dir, std::move(callbacks));
  if (cache_dir.empty()) return;  // online mode keeps its few superpixel maps in memory
  std::error_code ec;
  fs::create_directories(cache_dir, ec);
  if (ec) throw Error(ErrorKind::Output, cache_dir, "cannot create cache folder: " + ec.message());
}
Segmenter::~Segmenter() = default;
void Segmenter::add_frame(const ImageView& image) { impl_->add(image, "", ""); }
void Segmenter::add_frame(const ImageView& image, const std::string& input, const std::string& name) {
  impl_->add(image, input, name);
}
std::vector<std::pair<std::string, std::string>> Segmenter::resume_window(int w) { return impl_->resume(w); }
void Segmenter::finish() { impl_->finish(); }
std::size_t Segmenter::frames() const { return impl_->n_frames + (impl_->deferred ? 1 : 0); }
LabelMap Segmenter::labels(std::size_t i) const { return impl_->labels(i); }
Segmenter::PaintTable Segmenter::paint_table(std::size_t i) const { return impl_->paint_table(i); }
LabelMap Segmenter::labels_from(const PaintTable& table) const { return impl_->paint(table); }
int Segmenter::clusters() const { return impl_->n_clusters; }
std::vector<std::uint64_t> Segmenter::cluster_sizes() const { return impl_->sizes; }
const StageTimes& Segmenter::times() const { return impl_->t; }
void Segmenter::distribute(Comm& comm, int first_window, std::size_t first_frame) {
  if (impl_->n_frames != impl_->first_frame || !impl_->windows.empty())
    throw Error(ErrorKind::InvalidArgument, "", "Segmenter::distribute() after frames were added");
  impl_->comm = &comm;
  impl_->next_window = first_window;
  impl_->first_frame = impl_->n_frames = first_frame;
}
std::uint64_t Segmenter::global_bytes_per_iteration() const { return impl_->bytes_per_iteration; }
std::string Segmenter::compute_frame(const ImageView& image, std::uint64_t index, const std::string& input, const std::string& name) {
  return serialize(impl_->compute(image, index, input, name));
}
void Segmenter::add_computed_frame(const std::string& bytes, const std::string& where) {
  impl_->flush_deferred();  // the frame that waits for its pooling comes first
  impl_->append(deserialize_frame(bytes, where), where);
}

}  // namespace frontier_seg

// ---------------------------------------------------------------------------------------------
// Online segmenter: the offline local stage per window, then a persistent centroid bank.

#include "frontier_seg/online.hpp"
#include "temporal/online_bank.hpp"

namespace frontier_seg {

struct OnlineSegmenter::Impl {
  Segmenter seg;  // reused for the per-window local stage (superpixels, features, local k-means, merge)
  OnlineParams op;
  std::unique_ptr<OnlineBank> bank;  // made when the first window's dimension is known

  Impl(const PipelineParams& p, Backbone& bb, const OnlineParams& o, Callbacks cb) : seg(p, bb, "", std::move(cb)), op(o) {
    seg.impl_->memory_sp = true;
  }
  Segmenter::Impl& s() { return *seg.impl_; }

  std::deque<WindowResult> waiting;  // absorbed windows whose labels wait for commit_delay more

  // Takes the window just closed (if any) into the bank and emits the windows whose delay is over
  // (all of them when `all`).
  std::vector<EmittedFrame> take_window(bool all) {
    Segmenter::Impl& si = s();
    std::vector<EmittedFrame> out;
    if (!si.windows.empty()) {
      const auto t0 = Clock::now();
      WindowResult w = std::move(si.windows.back());
      si.windows.clear();
      if (!bank) bank = std::make_unique<OnlineBank>(si.p.k_global, static_cast<std::size_t>(si.dim), op, si.p.seed);
      bank->absorb(w.segments(), w.descriptors.data(), w.seg_pixels.data());
      waiting.push_back(std::move(w));
      si.t.global_clustering += since(t0);
    }
    while (!waiting.empty() && (all || waiting.size() > static_cast<std::size_t>(op.commit_delay))) {
      const WindowResult& w = waiting.front();
      const auto t0 = Clock::now();
      const std::vector<std::int32_t> lab = bank->label(w.segments(), w.descriptors.data());
      si.t.global_clustering += since(t0);
      // Emit: these labels are final.
      std::size_t off = 0;
      for (const FrameRecord& f : w.frames) {
        EmittedFrame e;
        e.index = f.index;
        e.labels = si.paint(f, lab.data() + off);
        off += static_cast<std::size_t>(f.n_segments);
        out.push_back(std::move(e));
      }
      waiting.pop_front();
    }
    return out;
  }
};

OnlineSegmenter::OnlineSegmenter(const PipelineParams& params, Backbone& backbone, const OnlineParams& online, Callbacks cb) {
  if (params.per_frame) throw Error(ErrorKind::InvalidArgument, "", "--online and --per-frame exclude each other");
  if (online.reservoir < 1) throw Error(ErrorKind::InvalidArgument, "", "online reservoir must hold >= 1 segment");
  if (online.refit_iterations < 0) throw Error(ErrorKind::InvalidArgument, "", "online refit iterations must be >= 0");
  if (!(online.novelty > 0)) throw Error(ErrorKind::InvalidArgument, "", "online novelty must be > 0");
  if (!(online.initial_fraction > 0 && online.initial_fraction <= 1))
    throw Error(ErrorKind::InvalidArgument, "", "online initial fraction must be in (0, 1]");
  if (online.commit_delay < 0) throw Error(ErrorKind::InvalidArgument, "", "online commit delay must be >= 0 windows");
  if (online.merges < 0) throw Error(ErrorKind::InvalidArgument, "", "online merges per window must be >= 0");
  if (online.seeding_trials < 0 || online.seeding_trials > kMaxSeedingTrials)
    throw Error(ErrorKind::InvalidArgument, "", "online seeding trials must be 0.." + std::to_string(kMaxSeedingTrials));
  if (online.update != "mean" && online.update != "reservoir")
    throw Error(ErrorKind::InvalidArgument, "", "online update must be mean or reservoir, got '" + online.update + "'");
  impl_ = std::make_unique<Impl>(params, backbone, online, std::move(cb));
}
OnlineSegmenter::~OnlineSegmenter() = default;

std::vector<EmittedFrame> OnlineSegmenter::push(const ImageView& image) {
  impl_->s().add(image, "", "");
  return impl_->take_window(false);
}

std::vector<EmittedFrame> OnlineSegmenter::flush() {
  impl_->s().close_window();
  return impl_->take_window(true);
}

int OnlineSegmenter::clusters() const { return impl_->bank ? impl_->bank->clusters() : 0; }
int OnlineSegmenter::ids_issued() const { return impl_->bank ? impl_->bank->ids_issued() : 0; }

std::size_t OnlineSegmenter::state_bytes() const {
  const Segmenter::Impl& si = *impl_->seg.impl_;
  std::size_t b = (impl_->bank ? impl_->bank->bytes() : 0) + si.cur_pooled.size() * sizeof(float);
  for (const auto& kv : si.sp_mem) b += kv.second.total() * kv.second.elemSize();
  for (const auto& f : si.cur) b += f.sp_pixels.size() * 8;
  for (const WindowResult& w : impl_->waiting) {
    b += w.descriptors.size() * sizeof(float) + w.seg_pixels.size() * sizeof(std::uint32_t);
    for (const FrameRecord& f : w.frames) b += f.sp_pixels.size() * 8;
  }
  return b;
}

const StageTimes& OnlineSegmenter::times() const { return impl_->seg.times(); }

}  // namespace frontier_seg

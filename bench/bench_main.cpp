// fs_bench: one table of speed ratios measured in one run on this machine.
//   fs_bench [--quick] [--threads N] [--json OUT] [--frontier-seg PATH] [--mnv2 WEIGHTS] | --only-bags | --only-png | --only-videos | --only-mpi [FRONTIER_SEG] | --only-cli FRONTIER_SEG | --only-rss FRONTIER_SEG
// Rows: sgemm rate, DINOv2 ViT-S/B/L forwards (random weights, fp32 and bf16) vs oneDNN's matmul
// rate at their layer shapes, MobileNetV2 (fp32, bf16),
// SLICO, k-means vs FAISS (and scikit-learn via bench/sklearn_kmeans.py when run by bench/run.sh),
// the segment pipeline per stage, peak RSS of a long vs a short run, bag reading (--only-bags) and
// video seeking (--only-videos).
#include <cblas.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fcntl.h>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <random>
#include <string>
#include <vector>

#include "backbones/dinov2.hpp"
#include "backbones/mobilenetv2.hpp"
#include "backbones/onednn.hpp"
#include "common/threads.hpp"
#include "demo/synthetic.hpp"
#include "frontier_seg/kmeans.hpp"
#include "frontier_seg/segmenter.hpp"
#include "common/memory.hpp"
#include "io/bag/mcap.hpp"
#include "io/bag/ros_image.hpp"
#include "io/frame_source.hpp"
#include "io/image_codec.hpp"
#include "io/image_convert.hpp"
#include "io/npy.hpp"
#include "io/png_direct.hpp"
#include "io/video_source.hpp"
#include "superpixels/slic.hpp"
#include "temporal/comm.hpp"
#include "temporal/global_kmeans.hpp"

#ifdef FS_HAVE_FAISS
#include <faiss/Clustering.h>
#include <faiss/IndexFlat.h>
#endif

namespace fs = std::filesystem;
using namespace frontier_seg;
using Clock = std::chrono::steady_clock;

namespace {

nlohmann::json g_out;

double seconds_of(const std::function<void()>& f, int reps) {
  double best = 1e30;
  for (int i = 0; i < reps; ++i) {
    auto t0 = Clock::now();
    f();
    best = std::min(best, std::chrono::duration<double>(Clock::now() - t0).count());
  }
  return best;
}

void row(const std::string& what, const std::string& value, const std::string& ratio) {
  std::printf("| %-52s | %-26s | %-34s |\n", what.c_str(), value.c_str(), ratio.c_str());
  std::fflush(stdout);
}

std::string fmt(const char* f, double a) {
  char b[128];
  std::snprintf(b, sizeof b, f, a);
  return b;
}

// The sgemm rate of this machine, 1536^3 products repeated for `seconds`: `sustained` is all
// their FLOPs over all their time, `burst` the fastest single product (~25 ms). On this shared
// VM single products range over 100-300 GFLOP/s from one 25 ms slice to the next, so a
// forward of ~2 s is compared with the sustained rate measured around it, not with the luckiest
// slice; both ratios are printed.
struct SgemmRate {
  double sustained = 0, burst = 0;
};
SgemmRate sgemm_rate(double seconds) {
  const int n = 1536;
  static std::vector<float> a(static_cast<std::size_t>(n) * n, 1.0f), b(a), c(a);
  const double flop = 2.0 * n * n * n;
  const auto t0 = Clock::now();
  double fastest = 1e30, total = 0;
  int products = 0;
  do {
    const auto t = Clock::now();
    cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, n, n, n, 1.0f, a.data(), n, b.data(), n, 0.0f, c.data(), n);
    fastest = std::min(fastest, std::chrono::duration<double>(Clock::now() - t).count());
    ++products;
    total = std::chrono::duration<double>(Clock::now() - t0).count();
  } while (total < seconds);
  return {flop * products / total / 1e9, flop / fastest / 1e9};
}

// A random-weight DINOv2 checkpoint in HF layout (the timing does not depend on the values).
void write_random_dinov2(const std::string& path, int D, int depth, int registers) {
  nlohmann::json h;
  std::vector<std::pair<std::string, std::vector<std::int64_t>>> t;
  t.push_back({"embeddings.cls_token", {1, 1, D}});
  if (registers) t.push_back({"embeddings.register_tokens", {1, registers, D}});
  t.push_back({"embeddings.mask_token", {1, D}});
  t.push_back({"embeddings.position_embeddings", {1, 1 + 37 * 37, D}});
  t.push_back({"embeddings.patch_embeddings.projection.weight", {D, 3, 14, 14}});
  t.push_back({"embeddings.patch_embeddings.projection.bias", {D}});
  for (int i = 0; i < depth; ++i) {
    const std::string p = "encoder.layer." + std::to_string(i) + ".";
    for (const char* n : {"norm1.weight", "norm1.bias", "norm2.weight", "norm2.bias", "layer_scale1.lambda1", "layer_scale2.lambda1",
                          "attention.attention.query.bias", "attention.attention.key.bias", "attention.attention.value.bias",
                          "attention.output.dense.bias", "mlp.fc2.bias"})
      t.push_back({p + n, {D}});
    for (const char* n : {"attention.attention.query.weight", "attention.attention.key.weight", "attention.attention.value.weight",
                          "attention.output.dense.weight"})
      t.push_back({p + n, {D, D}});
    t.push_back({p + "mlp.fc1.weight", {4 * D, D}});
    t.push_back({p + "mlp.fc1.bias", {4 * D}});
    t.push_back({p + "mlp.fc2.weight", {D, 4 * D}});
  }
  t.push_back({"layernorm.weight", {D}});
  t.push_back({"layernorm.bias", {D}});
  std::size_t off = 0;
  for (const auto& kv : t) {
    std::size_t n = 1;
    for (auto d : kv.second) n *= static_cast<std::size_t>(d);
    h[kv.first] = {{"dtype", "F32"}, {"shape", kv.second}, {"data_offsets", {off, off + 4 * n}}};
    off += 4 * n;
  }
  std::string hs = h.dump();
  std::ofstream o(path, std::ios::binary);
  const std::uint64_t hl = hs.size();
  o.write(reinterpret_cast<const char*>(&hl), 8);
  o << hs;
  std::mt19937 rng(1);
  std::normal_distribution<float> g(0.f, 0.02f);
  std::vector<float> buf(1 << 20);
  for (std::size_t left = off / 4; left > 0;) {
    const std::size_t n = std::min(left, buf.size());
    for (std::size_t i = 0; i < n; ++i) buf[i] = g(rng);
    o.write(reinterpret_cast<const char*>(buf.data()), static_cast<std::streamsize>(n * 4));
    left -= n;
  }
}

cv::Mat test_frame(int size) {
  DemoVideo v = render_demo_video((fs::temp_directory_path() / "fs_bench_frame").string(), 1, 640, 480, 3);
  cv::Mat m = cv::imread(v.frames_dir + "/0000.png");
  return resize_square(m, size);
}

// A camera bag of `n` 640x480 rgb8 frames with zstd chunks (our writer: the bench measures reading).
void write_camera_bag(const std::string& path, int n) {
  DemoVideo v = render_demo_video((fs::temp_directory_path() / "fs_bench_bag").string(), 8, 640, 480, 5);
  std::vector<cv::Mat> rgb;
  for (int i = 0; i < 8; ++i) {
    cv::Mat m = cv::imread(v.frames_dir + "/" + fmt("%04.0f", i) + ".png"), r;
    cv::cvtColor(m, r, cv::COLOR_BGR2RGB);
    rgb.push_back(r);
  }
  bag::McapWriter w(path);
  const std::uint16_t ch = w.add_channel(w.add_schema("sensor_msgs/msg/Image", bag::ros2msg_image_schema()), "/camera/image_raw");
  for (int i = 0; i < n; ++i) {
    const cv::Mat& f = rgb[static_cast<std::size_t>(i % 8)];
    const std::int64_t t = 1700000000LL * 1000000000LL + i * 33333333LL;
    w.write(ch, static_cast<std::uint64_t>(t), static_cast<std::uint64_t>(t),
            bag::encode_cdr_image(t, "camera", 480, 640, "rgb8", 640 * 3, f.data, f.total() * 3));
  }
  w.close();
}

// Child mode: decode every frame of a bag, print frames/s and peak RSS.
int read_bag_child(const std::string& path) {
  auto t0 = Clock::now();
  auto src = FrameSource::open(path);
  cv::Mat bgr;
  FrameRef ref;
  std::size_t n = 0;
  while (src->next(bgr, ref)) ++n;
  const double s = std::chrono::duration<double>(Clock::now() - t0).count();
  std::printf("%zu %.1f %.1f", n, n / s, peak_rss_mib());
  return 0;
}

// Bags: reading + decoding a 1000-frame 640x480 rgb8 MCAP (zstd chunks), and its memory against
// a 100-frame one (lazy chunk-by-chunk reading: the same). Each in a fresh child process.
void bench_bags(const fs::path& tmp, const char* self) {
  const int big = 1000, small = 100;
  const std::string b1 = (tmp / "cam1000.mcap").string(), b0 = (tmp / "cam100.mcap").string();
  const double ws = seconds_of([&] { write_camera_bag(b1, big); }, 1);
  write_camera_bag(b0, small);
  auto child = [&](const std::string& bag) {
    const std::string log = (tmp / "readbag.txt").string();
    const std::string cmd = std::string("'") + self + "' --only-read-bag '" + bag + "' > '" + log + "'";
    double n = 0, fps = 0, rss = -1;
    if (std::system(cmd.c_str()) == 0) {
      std::ifstream in(log);
      in >> n >> fps >> rss;
    }
    return std::array<double, 3>{n, fps, rss};
  };
  const auto r1 = child(b1), r0 = child(b0);
  row("bag read+decode, 1000 frames 640x480 rgb8 MCAP zstd", fmt("%.0f frames/s", r1[1]),
      fmt("target >= 300; %.0f MB file", fs::file_size(b1) / 1e6));
  row("  peak RSS reading 100 vs 1000 frames", fmt("%.0f MiB", r0[2]) + fmt(" vs %.0f MiB", r1[2]), fmt("%.2fx (lazy: ~1x)", r1[2] / r0[2]));
  row("  writing it (our MCAP writer, zstd level 3)", fmt("%.0f frames/s", big / ws), "");
  // A rank starting at its block (frame 900 of 1000): by the bag's index vs reading up to it.
  auto to_frame = [&](bool by_index) {
    auto src = FrameSource::open(b1);
    cv::Mat bgr;
    FrameRef ref;
    if (!by_index || !src->seek(900))
      for (int i = 0; i < 900 && src->skip(ref); ++i) {
      }
    src->next(bgr, ref);
    return ref.index;
  };
  std::size_t at_seek = 0, at_skip = 0;
  const double s_seek = seconds_of([&] { at_seek = to_frame(true); }, 3), s_skip = seconds_of([&] { at_skip = to_frame(false); }, 3);
  row("  to frame 900 of it: by the index vs reading past 900", fmt("%.1f ms", 1e3 * s_seek) + fmt(" vs %.0f ms", 1e3 * s_skip),
      fmt("%.0fx", s_skip / s_seek) + (at_seek == 900 && at_skip == 900 ? "" : " (WRONG FRAME)"));
  g_out["bag_seek_ms"] = 1e3 * s_seek;
  g_out["bag_skip_ms"] = 1e3 * s_skip;
  g_out["bag"] = {{"read_fps", r1[1]}, {"frames", r1[0]}, {"rss_mib_100", r0[2]}, {"rss_mib_1000", r1[2]}, {"write_fps", big / ws}};
  fs::remove(b1);
  fs::remove(b0);
}

// Videos: a rank starting at its block of a 1000-frame 640x480 H.264 video (written by the ffmpeg
// tool, B-frames, libx264's default GOP of 250 and a 2 s one of 50): seeking by the packet index
// vs decoding every frame before it (cv::VideoCapture::grab, what ranks did before), and decoding
// throughput against cv::VideoCapture's (the same libavcodec underneath).
// The first n PNG frames of a CamVid split in ../shared whose names start with `prefix`, in name
// order (none without ../shared).
std::vector<std::string> camvid_frames(const std::string& split, const std::string& prefix, std::size_t n) {
  const std::string camvid = std::string(FS_SOURCE_DIR_BENCH) + "/../shared/data/camvid/CamVid/" + split;
  std::vector<std::string> paths;
  if (!fs::exists(camvid)) return paths;
  for (const auto& e : fs::directory_iterator(camvid))
    if (e.path().extension() == ".png" && e.path().filename().string().rfind(prefix, 0) == 0) paths.push_back(e.path().string());
  std::sort(paths.begin(), paths.end());
  paths.resize(std::min(paths.size(), n));
  return paths;
}

// PNG frames (the input of folder and list runs): the direct path (libdeflate, src/io/png_direct)
// against libpng + zlib on the same files, side by side, best of 3 passes each.
void bench_png_frames() {
  const std::vector<std::string> paths = camvid_frames("test", "", 160);
  if (paths.empty()) {
    row("PNG frame decode", "skipped: needs ../shared CamVid", "");
    return;
  }
  std::vector<std::vector<std::uint8_t>> files;
  for (const std::string& p : paths) {
    std::ifstream in(p, std::ios::binary);
    files.emplace_back(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  cv::Mat m;
  const double direct = seconds_of([&] {
    for (const auto& f : files) decode_png_direct(f.data(), f.size(), ImageRead::color, m);
  }, 3);
  const double libpng = seconds_of([&] {
    for (const auto& f : files) codec_detail::decode_png_libpng(f.data(), f.size(), ImageRead::color, m);
  }, 3);
  const double n = static_cast<double>(files.size());
  row("PNG frame decode, " + std::to_string(files.size()) + " CamVid frames " + std::to_string(m.cols) + "x" + std::to_string(m.rows),
      fmt("direct %.2f ms", 1e3 * direct / n) + fmt(", libpng %.2f ms", 1e3 * libpng / n), fmt("%.2fx", libpng / direct));
  g_out["png_decode_ms_direct"] = 1e3 * direct / n;
  g_out["png_decode_ms_libpng"] = 1e3 * libpng / n;
}

void bench_videos(const fs::path& tmp) {
  for (int gop : {250, 50}) {
    const std::string v = (tmp / ("cam1000_g" + std::to_string(gop) + ".mp4")).string();
    const std::string cmd = "ffmpeg -nostdin -hide_banner -loglevel error -y -f lavfi -i testsrc2=size=640x480:rate=25 -frames:v 1000 "
                            "-c:v libx264 -preset veryfast -g " + std::to_string(gop) + " -pix_fmt yuv420p '" + v + "'";
    if (std::system(cmd.c_str()) != 0) {
      row("video seek", "skipped", "ffmpeg not found (scripts/setup.sh installs it)");
      return;
    }
    std::size_t at_seek = 0, at_grab = 0, decoded = 0;
    const double s_seek = seconds_of([&] {
      VideoFileSource src(v, 1);
      cv::Mat bgr;
      FrameRef ref;
      if (src.seek(900) && src.next(bgr, ref)) at_seek = ref.index;
      decoded = src.frames_decoded();
    }, 3);
    const double s_grab = seconds_of([&] {
      cv::VideoCapture cap(v, cv::CAP_FFMPEG);
      std::size_t i = 0;
      while (i < 900 && cap.grab()) ++i;
      cv::Mat f;
      if (cap.read(f)) at_grab = i;
    }, 3);
    row("video, to frame 900 of 1000 (640x480 H.264, GOP " + std::to_string(gop) + ")", fmt("%.0f ms", 1e3 * s_seek) + fmt(" vs %.0f ms", 1e3 * s_grab),
        fmt("%.1fx; index vs grab; ", s_grab / s_seek) + std::to_string(decoded) + " frames decoded" +
            (at_seek == 900 && at_grab == 900 ? "" : " (WRONG FRAME)"));
    g_out["video_seek_ms_g" + std::to_string(gop)] = 1e3 * s_seek;
    g_out["video_grab_ms_g" + std::to_string(gop)] = 1e3 * s_grab;
    if (gop == 250) {
      // Every open reads the packets once (the index numbers the frames): its cost per megabyte.
      const double s_open = seconds_of([&] { VideoFileSource src(v, 1); }, 3);
      const double mb = static_cast<double>(fs::file_size(v)) / 1e6;
      const double frames = static_cast<double>(VideoFileSource(v, 1).exact_size());
      row("  opening it (packet index, no decoding)", fmt("%.1f ms", 1e3 * s_open) + fmt(" for %.1f MB", mb),
          fmt("%.1f us per frame, ", 1e6 * s_open / frames) + fmt("%.0f MB/s", mb / s_open));
      g_out["video_open_ms"] = 1e3 * s_open;
      const int n = 300;
      const double ours = seconds_of([&] {
        VideoFileSource src(v, 1);
        cv::Mat bgr;
        FrameRef ref;
        for (int i = 0; i < n && src.next(bgr, ref); ++i) {
        }
      }, 3);
      const double cvs = seconds_of([&] {
        cv::VideoCapture cap(v, cv::CAP_FFMPEG);
        cv::Mat f;
        for (int i = 0; i < n && cap.read(f); ++i) {
        }
      }, 3);
      row("  decoding it to BGR: ours vs cv::VideoCapture", fmt("%.0f", n / ours) + fmt(" vs %.0f frames/s", n / cvs), fmt("%.2fx", cvs / ours));
      g_out["video_decode_fps"] = n / ours;
      g_out["video_decode_fps_opencv"] = n / cvs;
    }
    fs::remove(v);
  }
}

// Child mode under mpirun: the global stage alone on `n` synthetic descriptors (d, k) split over
// the ranks; rank 0 prints seconds per Lloyd iteration, bytes sent per iteration and peak RSS.
int mpi_global_child(int argc, char** argv, std::size_t n, std::size_t d, int k) {
  comm_init(&argc, &argv);
  Comm& c = world();
  const std::size_t r = static_cast<std::size_t>(c.rank()), nr = static_cast<std::size_t>(c.size());
  const std::size_t i0 = n * r / nr, i1 = n * (r + 1) / nr;
  std::vector<float> x((i1 - i0) * d);
  std::vector<std::uint32_t> w(i1 - i0);
  for (std::size_t i = i0; i < i1; ++i) {  // the same points whatever the split: seeded by index
    std::mt19937 g(static_cast<std::uint32_t>(i));
    std::normal_distribution<float> nd(0.f, 1.f);
    const float centre = static_cast<float>(i % 37);
    for (std::size_t j = 0; j < d; ++j) x[(i - i0) * d + j] = 0.05f * centre * ((j % 5) - 2.f) + nd(g);
    w[i - i0] = 1 + static_cast<std::uint32_t>(i % 400);
  }
  KMeansParams p;
  p.k = k;
  p.n_init = 1;
  p.max_iter = 5;
  p.tol = 0;
  c.barrier();
  const auto t0 = Clock::now();
  const GlobalKMeans g = global_kmeans(c, i1 - i0, d, x.data(), w.data(), p);
  const double s = std::chrono::duration<double>(Clock::now() - t0).count();
  double rss = peak_rss_mib();
  c.max(&rss, 1);
  if (c.rank() == 0) std::printf("%.4f %llu %d %.0f %.6g", s / std::max(1, g.iterations), static_cast<unsigned long long>(g.bytes_per_iteration), g.iterations, rss, g.inertia);
  comm_finalize();
  return 0;
}

// `segment` through mpirun -np `ranks` (1: plain); wall seconds, -1 when it failed.
double segment_seconds(const std::string& cli, const std::vector<std::string>& args, int ranks, const std::string& env = "") {
  std::string cmd = env.empty() ? "" : env + " ";
  cmd += ranks > 1 ? "OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 mpirun --oversubscribe -np " + std::to_string(ranks) + " " : "";
  cmd += "'" + cli + "'";
  for (const auto& a : args) cmd += " '" + a + "'";
  cmd += " > /dev/null 2>&1";
  const auto t0 = Clock::now();
  const int rc = std::system(cmd.c_str());
  return rc == 0 ? std::chrono::duration<double>(Clock::now() - t0).count() : -1;
}

// The issue's own row: the whole `segment` command (start-up, weights, PNG decoding and label
// writing included) on 40 real CamVid video frames, as a user runs it.
void bench_cli(const fs::path& tmp, const std::string& cli, const std::string& mnv2, int nt, bool quick) {
  const std::vector<std::string> paths = camvid_frames("val", "0016E5_", 40);
  if (!cli.empty() && fs::exists(mnv2) && !paths.empty()) {
    const std::string list = (tmp / "camvid40.txt").string();
    {
      std::ofstream l(list);
      for (const auto& p : paths) l << p << "\n";
    }
    // Alternating with the same command on 4 KB pages: the launcher (tools/launcher.c) puts
    // malloc's memory on transparent huge pages unless GLIBC_TUNABLES says otherwise.
    const std::string small_pages = "GLIBC_TUNABLES=glibc.malloc.hugetlb=0";
    double best = 1e300, best_small = 1e300, sum = 0;
    const int rounds = quick ? 1 : 5;
    for (int round = 0; round < rounds; ++round)
      for (const bool small : {false, true}) {
        const double t = segment_seconds(cli, {"segment", list, "-o", (tmp / "camvid40").string(), "--backbone", "mobilenetv2", "--weights", mnv2,
                                               "--threads", std::to_string(nt), "-q"}, 1, small ? small_pages : "");
        double& b = small ? best_small : best;
        b = t < 0 || b < 0 ? -1 : std::min(b, t);
        if (!small) sum = t < 0 || sum < 0 ? -1 : sum + t;
      }
    // The target is the mean: a user runs the command once.
    const double mean = sum > 0 ? sum / rounds : -1;
    row("segment CLI, mobilenetv2, " + std::to_string(paths.size()) + " CamVid 0016E5 frames 480x360, whole command" + (quick ? "" : ", mean of 5"),
        mean > 0 ? fmt("%.2f frames/s", paths.size() / mean) + fmt(" (%.2f s", mean) + fmt("; best %.2f s)", best) : std::string("failed"),
        "target >= 20 frames/s");
    row("  same, " + small_pages + " (4 KB pages), best against best",
        best_small > 0 ? fmt("%.2f frames/s", paths.size() / best_small) + fmt(" (%.2f s)", best_small) : std::string("failed"),
        best > 0 && best_small > 0 ? fmt("huge pages %.2fx faster", best_small / best) : std::string(""));
    g_out["pipeline"]["mobilenetv2 CLI camvid40"] = {{"fps", mean > 0 ? paths.size() / mean : -1.0}, {"seconds", mean}, {"seconds_best", best},
                                                      {"seconds_4k_pages", best_small}};
  }
}

// MPI: 2 ranks x 1 thread against 1 process x 1 thread on 160 CamVid frames with MobileNetV2,
// and the global stage on 10^6 synthetic descriptors over 1 and 2 ranks.
void bench_mpi(const fs::path& tmp, const std::string& cli, const std::string& mnv2, const char* self, bool quick) {
  if (std::system("command -v mpirun > /dev/null 2>&1") != 0) {
    row("MPI rows", "skipped: no mpirun", "scripts/setup.sh installs openmpi-bin");
    return;
  }
  const std::vector<std::string> paths = camvid_frames("test", "", 160);
  if (!cli.empty() && fs::exists(mnv2) && !paths.empty()) {
    const std::string list = (tmp / "mpi160.txt").string();
    {
      std::ofstream l(list);
      for (const auto& p : paths) l << p << "\n";
    }
    // Default window (100): 160 frames are 2 windows of 100 and 60 frames; the ranks compute 80
    // frames each and rank 1 hands frames 80-99 to window 0's owner. --window 40: 2 windows each.
    for (const char* window : {"40", "100"}) {
    auto args = [&](const std::string& out) {
      return std::vector<std::string>{"segment", list, "-o", out, "--backbone", "mobilenetv2", "--weights", mnv2, "--threads", "1", "-q",
                                      "--window", window};
    };
    // Five rounds, alternating, the fastest of each: this 2-core VM's other tenants moved one
    // command by 15-25 % between runs minutes apart (17.7 vs 20.5 s, 18.7 vs 22.8 s), more than
    // the effects measured here.
    double one = 1e300, two = 1e300;
    for (int round = 0; round < (quick ? 1 : 5); ++round) {
      const double a = segment_seconds(cli, args((tmp / "mpi1").string()), 1), b = segment_seconds(cli, args((tmp / "mpi2").string()), 2);
      one = a < 0 || one < 0 ? -1 : std::min(one, a);
      two = b < 0 || two < 0 ? -1 : std::min(two, b);
    }
    double rss1 = -1, rss2 = -1;
    {
      std::ifstream a((tmp / "mpi1/run.json").string()), b((tmp / "mpi2/run.json").string());
      const nlohmann::json ja = nlohmann::json::parse(a, nullptr, false), jb = nlohmann::json::parse(b, nullptr, false);
      if (ja.is_object()) rss1 = ja.value("peak_rss_mib", -1.0);
      if (jb.is_object() && jb.contains("mpi"))
        for (const auto& r : jb["mpi"]["per_rank"]) rss2 = std::max(rss2, r.value("peak_rss_mib", -1.0));
    }
    row(std::string("segment 160 CamVid, mobilenetv2, 1 thread, --window ") + window + (quick ? "" : ", best of 5"), fmt("1 process %.1f s", one) + fmt(", 2 ranks %.1f s", two),
        fmt("%.2fx throughput (target >= 1.7x)", one / two));
    row("  peak RSS: 1 process vs largest rank of 2", fmt("%.0f MiB", rss1) + fmt(" vs %.0f MiB", rss2), "");
    g_out[std::string("mpi_window_") + window] = {{"one_process_s", one}, {"two_ranks_s", two}, {"speedup", one / two},
                                                   {"rss_mib_one", rss1}, {"rss_mib_rank_max", rss2}};
    }
  } else {
    row("MPI segment row", "skipped: needs ../shared CamVid + MobileNetV2 weights", "");
  }
  const std::size_t n = quick ? 100000 : 1000000, d = 448;
  const int k = 50;
  for (int ranks : {1, 2}) {
    const std::string log = (tmp / "mpiglobal.txt").string();
    const std::string cmd = "OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 mpirun --oversubscribe -np " + std::to_string(ranks) +
                            " '" + self + "' --mpi-global " + std::to_string(n) + " " + std::to_string(d) + " " + std::to_string(k) + " > '" + log + "' 2>/dev/null";
    double it_s = -1, bytes = 0, iters = 0, rss = 0;
    if (std::system(cmd.c_str()) == 0) {
      std::ifstream in(log);
      in >> it_s >> bytes >> iters >> rss;
    }
    row("global k-means " + std::to_string(n) + " x 448, K=50, " + std::to_string(ranks) + " rank" + (ranks > 1 ? "s" : ""),
        fmt("%.2f s/iteration", it_s), fmt("%.0f kB sent/rank/iteration", bytes / 1e3) + fmt(", RSS %.0f MiB/rank", rss));
    g_out["mpi_global_" + std::to_string(ranks)] = {{"s_per_iteration", it_s}, {"bytes_per_iteration", bytes}, {"peak_rss_mib", rss}};
  }
}

// Runs `segment` and returns the peak RSS its run.json records (MiB), -1 when it failed. The
// child's own wait4 ru_maxrss would include the resident pages this (large) process had when it
// forked: exec keeps that high-water mark, which made 100 and 1000 frames read the same.
double peak_rss_mib_of(const std::vector<std::string>& argv, const std::string& outdir) {
  pid_t pid = fork();
  if (pid == 0) {
    std::vector<char*> a;
    for (const auto& s : argv) a.push_back(const_cast<char*>(s.c_str()));
    a.push_back(nullptr);
    int devnull = ::open("/dev/null", 1);
    dup2(devnull, 1);
    dup2(devnull, 2);
    execv(a[0], a.data());
    _exit(127);
  }
  int st = 0;
  waitpid(pid, &st, 0);
  if (!WIFEXITED(st) || WEXITSTATUS(st) != 0) return -1;
  std::ifstream in(outdir + "/run.json");
  const nlohmann::json rj = nlohmann::json::parse(in, nullptr, false);
  return rj.is_object() && rj.contains("peak_rss_mib") ? rj["peak_rss_mib"].get<double>() : -1;
}

// Peak RSS of a long vs a short run (separate processes), offline and online.
void bench_rss(const fs::path& tmp, const std::string& cli, int nt, bool quick) {
  if (cli.empty()) return;
  const int longn = quick ? 300 : 1000;
  DemoVideo v = render_demo_video((tmp / "rss").string(), longn, 320, 240, 5);
  std::ofstream l100(tmp / "rss100.txt"), llong(tmp / "rsslong.txt");
  for (int i = 0; i < longn; ++i) {
    char n[32];
    std::snprintf(n, sizeof n, "/%04d.png", i);
    if (i < 100) l100 << v.frames_dir << n << "\n";
    llong << v.frames_dir << n << "\n";
  }
  l100.close();
  llong.close();
  for (bool on : {false, true}) {
    auto args = [&](const std::string& list, const std::string& out) {
      std::vector<std::string> argv_{cli, "segment", list, "-o", out, "--size", "256", "--region-size", "15", "-q",
                                 "--threads", std::to_string(nt)};
      if (on) argv_.insert(argv_.end(), {"--online", "--window", "10"});
      return argv_;
    };
    const double a = peak_rss_mib_of(args((tmp / "rss100.txt").string(), (tmp / "rss100").string()), (tmp / "rss100").string());
    const double b = peak_rss_mib_of(args((tmp / "rsslong.txt").string(), (tmp / "rsslong").string()), (tmp / "rsslong").string());
    row(std::string("peak RSS, segment") + (on ? " --online" : "") + " 100 vs " + std::to_string(longn) + " frames (color, 256^2)",
        fmt("%.0f MiB", a) + fmt(" vs %.0f MiB", b), fmt("%.2fx (target <= 1.2x)", b / a));
    g_out[on ? "rss_mib_online" : "rss_mib"] = {{"100", a}, {std::to_string(longn), b}};
  }
}

}  // namespace

int main(int argc, char** argv) {
  bool quick = false;
  int threads = 0;
  std::string json_out, cli, mnv2 = std::string(FS_SOURCE_DIR_BENCH) + "/../shared/weights/mobilenet_v2_imagenet.safetensors";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "-h" || a == "--help") {  // the whole bench takes ~10 minutes: not what a --help should start
      std::printf("fs_bench [--quick] [--threads N] [--json OUT] [--frontier-seg PATH] [--mnv2 WEIGHTS]\n"
                  "fs_bench --only-bags | --only-png | --only-videos | --only-mpi [FRONTIER_SEG] | --only-cli FRONTIER_SEG | --only-rss FRONTIER_SEG\n"
                  "One table of speed ratios, each measured side by side in this run (bench/run.sh runs it with the references).\n");
      return 0;
    }
    if (a == "--quick") quick = true;
    else if (a == "--threads" && i + 1 < argc) threads = std::atoi(argv[++i]);
    else if (a == "--json" && i + 1 < argc) json_out = argv[++i];
    else if (a == "--frontier-seg" && i + 1 < argc) cli = argv[++i];
    else if (a == "--mnv2" && i + 1 < argc) mnv2 = argv[++i];
  }
  // Child mode for the capped-ISA row: the precision auto resolves to and its forward time.
  if (argc == 3 && std::string(argv[1]) == "--only-mnv2") {
    BackboneOptions bo;
    bo.name = "mobilenetv2";
    bo.weights = argv[2];
    std::unique_ptr<Backbone> m = make_backbone(bo);
    cv::Mat img = test_frame(512);
    m->extract(view_of(img, PixelFormat::BGR8));
    const double s = seconds_of([&] { m->extract(view_of(img, PixelFormat::BGR8)); }, 10);
    std::printf("isa %s, auto -> %s, %.1f ms/frame", backbone_isa().c_str(), m->precision().c_str(), 1e3 * s);
    return 0;
  }
  if (argc == 3 && std::string(argv[1]) == "--only-read-bag") return read_bag_child(argv[2]);
  if (argc == 5 && std::string(argv[1]) == "--mpi-global")
    return mpi_global_child(argc, argv, std::stoull(argv[2]), std::stoull(argv[3]), std::atoi(argv[4]));
  if (argc >= 2 && std::string(argv[1]) == "--only-mpi") {
    const fs::path tmp = fs::temp_directory_path() / "fs_bench";
    fs::create_directories(tmp);
    bench_mpi(tmp, argc > 2 ? argv[2] : "", std::string(FS_SOURCE_DIR_BENCH) + "/../shared/weights/mobilenet_v2_imagenet.safetensors", argv[0], false);
    return 0;
  }
  if (argc >= 2 && std::string(argv[1]) == "--only-cli") {
    const fs::path tmp = fs::temp_directory_path() / "fs_bench";
    fs::create_directories(tmp);
    bench_cli(tmp, argc > 2 ? argv[2] : "", std::string(FS_SOURCE_DIR_BENCH) + "/../shared/weights/mobilenet_v2_imagenet.safetensors", set_threads(0), false);
    return 0;
  }
  if (argc >= 2 && std::string(argv[1]) == "--only-rss") {
    const fs::path tmp = fs::temp_directory_path() / "fs_bench";
    fs::create_directories(tmp);
    bench_rss(tmp, argc > 2 ? argv[2] : "", set_threads(0), false);
    return 0;
  }
  if (argc == 2 && std::string(argv[1]) == "--only-png") {
    bench_png_frames();
    return 0;
  }
  if (argc == 2 && (std::string(argv[1]) == "--only-bags" || std::string(argv[1]) == "--only-videos")) {
    const fs::path tmp = fs::temp_directory_path() / "fs_bench";
    fs::create_directories(tmp);
    if (std::string(argv[1]) == "--only-bags") bench_bags(tmp, argv[0]);
    else bench_videos(tmp);
    return 0;
  }
  const int nt = set_threads(threads);
  std::printf("Frontier-Seg bench, %d threads%s\n\n", nt, quick ? " (quick)" : "");
  std::printf("| %-52s | %-26s | %-34s |\n|%s|%s|%s|\n", "what", "measured", "ratio", std::string(54, '-').c_str(),
              std::string(28, '-').c_str(), std::string(36, '-').c_str());
  const SgemmRate gf = sgemm_rate(quick ? 0.5 : 2.0);
  row("sgemm 1536^3 (OpenBLAS), for reference", fmt("%.0f GFLOP/s sustained", gf.sustained) + fmt(", %.0f best", gf.burst), "");
  g_out["sgemm_gflops"] = gf.sustained;
  g_out["sgemm_gflops_burst"] = gf.burst;

  // DINOv2 forwards on oneDNN, fp32 and bf16, each against its roofline: the forward's GEMM FLOPs
  // at oneDNN's matmul rate for that precision at the layer shapes (QKV, output, fc1, fc2, patch
  // embedding, and the attention products Q.K^T and P.V per head), measured right before.
  std::printf("(oneDNN dispatches to %s; native bf16: %s)\n", backbone_isa().c_str(), native_bf16() ? "yes" : "no");
  g_out["onednn_isa"] = backbone_isa();
  const fs::path tmp = fs::temp_directory_path() / "fs_bench";
  fs::create_directories(tmp);
  struct Vit { const char* name; int D, depth; };
  std::vector<Vit> vits = {{"ViT-S/14", 384, 12}, {"ViT-B/14", 768, 12}, {"ViT-L/14", 1024, 24}};
  if (quick) vits = {{"ViT-B/14", 768, 12}};
  const std::string vits_path = (tmp / "ViT-S-pipeline.safetensors").string();
  write_random_dinov2(vits_path, 384, 12, 4);
  for (const Vit& v : vits) {
    const std::string path = (tmp / (std::string(v.name).substr(0, 5) + ".safetensors")).string();
    write_random_dinov2(path, v.D, v.depth, 4);
    const int size = 518, g = size / 14, T = 1 + 4 + g * g;
    cv::Mat img = test_frame(size);
    for (Precision prec : {Precision::F32, Precision::BF16}) {
      if (prec == Precision::BF16 && !native_bf16() && backbone_isa().rfind("avx512_core", 0) != 0) continue;
      const bool bf = prec == Precision::BF16;
      // Roofline at the layer shapes: {rows, in, out, times per forward}.
      const int D = v.D;
      const std::vector<std::array<int, 4>> shapes = {{T, D, 3 * D, v.depth}, {T, D, D, v.depth}, {T, D, 4 * D, v.depth},
                                                       {T, 4 * D, D, v.depth}, {g * g, 588, D, 1},
                                                       {T, 64, T, v.depth * D / 64}, {T, T, 64, v.depth * D / 64}};
      double roof_s = 0, flops = 0;
      for (const auto& sh : shapes) {
        std::vector<float> w(static_cast<std::size_t>(sh[1]) * sh[2], 0.01f), bias(static_cast<std::size_t>(sh[2]), 0.0f);
        std::vector<float> x(static_cast<std::size_t>(sh[0]) * sh[1], 0.5f), y(static_cast<std::size_t>(sh[0]) * sh[2]);
        std::vector<std::uint16_t> x16(x.size());
        dnn::to_bf16(x.size(), x.data(), x16.data());
        dnn::Linear::Options o;
        o.bf16 = bf;
        dnn::Linear lin(sh[1], sh[2], w.data(), bias.data(), nullptr, o);
        const void* src = bf ? static_cast<const void*>(x16.data()) : x.data();
        lin.run(sh[0], src, y.data());
        const double sec = seconds_of([&] { lin.run(sh[0], src, y.data()); }, 5);
        const double f = 2.0 * sh[0] * sh[1] * sh[2] * sh[3];
        roof_s += sec * sh[3];
        flops += f;
      }
      DinoV2 model(path, -1, prec);
      model.extract(view_of(img, PixelFormat::BGR8));  // steady state, as on a video: buffers and primitives made
      const double s = seconds_of([&] { model.extract(view_of(img, PixelFormat::BGR8)); }, quick ? 1 : 3);
      row(std::string("DINOv2 ") + v.name + " forward 518^2, " + precision_name(prec), fmt("%.0f ms/frame", 1e3 * s),
          fmt("%.2fx its roofline", s / roof_s) + fmt(" (%.0f GFLOP", flops / 1e9) + fmt(" at %.0f GFLOP/s)", flops / roof_s / 1e9));
      g_out["dinov2"][v.name][precision_name(prec)] = {{"ms", 1e3 * s}, {"gflop", flops / 1e9}, {"roofline_ms", 1e3 * roof_s},
                                                       {"x_roofline", s / roof_s}};
    }
    if (std::string(v.name) != "ViT-B/14") fs::remove(path);
  }
  const std::string vitb_path = (tmp / "ViT-B.safetensors").string();

  // MobileNetV2 at 512^2.
  if (fs::exists(mnv2)) {
    cv::Mat img = test_frame(512);
    for (Precision prec : {Precision::F32, Precision::BF16}) {
      MobileNetV2 m(mnv2, -1, prec);
      m.extract(view_of(img, PixelFormat::BGR8));
      const double s = seconds_of([&] { m.extract(view_of(img, PixelFormat::BGR8)); }, 10);
      row(std::string("MobileNetV2 hypercolumn forward 512^2, ") + precision_name(prec), fmt("%.1f ms/frame", 1e3 * s),
          prec == Precision::BF16 ? "target <= 12 ms" : "");
      g_out["mobilenetv2_ms"][precision_name(prec)] = 1e3 * s;
    }
    // A CPU without native bf16, as oneDNN sees one under ONEDNN_MAX_CPU_ISA (read when it
    // starts, so in a child): --precision auto must pick fp32 there.
    if (!cli.empty()) {
      const std::string log = (tmp / "capped.txt").string(), npy = (tmp / "capped.npy").string();
      const std::string frame = (tmp / "capped.png").string();
      cv::imwrite(frame, img);
      const std::string cmd = "ONEDNN_MAX_CPU_ISA=AVX512_CORE " + std::string(argv[0]) + " --only-mnv2 " + mnv2 + " > " + log + " 2>&1";
      const int rc = std::system(cmd.c_str());
      std::ifstream in(log);
      std::string line, all;
      while (std::getline(in, line)) all += line;
      row("MobileNetV2 512^2, ONEDNN_MAX_CPU_ISA=AVX512_CORE, auto", rc == 0 ? all : "failed", "auto picks fp32 without native bf16");
    }
  } else {
    row("MobileNetV2 forward 512^2", "skipped: no weights", mnv2);
  }

  // SLICO at 512^2: ours and OpenCV ximgproc's on the same frame.
  {
    cv::Mat img = test_frame(512);
    double ms[2];
    int n[2];
    for (int ours = 0; ours < 2; ++ours) {
      SuperpixelParams sp;
      sp.fast_slico = ours == 1;
      ms[ours] = 1e3 * seconds_of([&] { n[ours] = compute_superpixels(img, sp).count; }, 3);
    }
    row("SLICO 512^2, region 30, ours", fmt("%.1f ms/frame", ms[1]), fmt("%.0f superpixels; target <= 40 ms", n[1]));
    row("  OpenCV ximgproc SLICO, same frame", fmt("%.1f ms/frame", ms[0]), fmt("ours %.1fx faster", ms[0] / ms[1]));
    g_out["slico_ms"] = {{"ours", ms[1]}, {"opencv", ms[0]}};
  }

  // k-means: one window of the paper's setting, and the global stage's size.
  struct KCase { const char* what; std::size_t n, d; int k; };
  std::vector<KCase> kc = {{"k-means n=29000 d=768 K=100 (local window)", 29000, 768, 100},
                           {"k-means n=5000 d=768 K=50 (global stage)", 5000, 768, 50}};
  for (const KCase& c : kc) {
    // Clustered data like region descriptors: noisy copies of 300 unit directions.
    std::mt19937 rng(7);
    std::normal_distribution<float> g(0.f, 1.f);
    std::vector<float> centres(300 * c.d), x(c.n * c.d);
    for (auto& v : centres) v = g(rng);
    for (std::size_t i = 0; i < c.n; ++i)
      for (std::size_t j = 0; j < c.d; ++j) x[i * c.d + j] = centres[(i % 300) * c.d + j] + 0.8f * g(rng);
    const std::string npy = (tmp / (std::string("kmeans_") + std::to_string(c.n) + ".npy")).string();
    write_npy(npy, {c.n, c.d}, x.data());
    KMeansParams kp;
    kp.k = c.k;
    KMeansResult r;
    const double s = seconds_of([&] { r = kmeans(c.n, c.d, x.data(), kp); }, 2);
    row(c.what, fmt("ours %.2f s", s) + fmt(", inertia %.4g", r.inertia), fmt("%.0f Lloyd iterations (best of 3 restarts)", r.iterations));
    g_out["kmeans"][c.what] = {{"ours_s", s}, {"ours_inertia", r.inertia}, {"npy", npy}, {"k", c.k}};
#ifdef FS_HAVE_FAISS
    faiss::ClusteringParameters cp;
    cp.niter = kp.max_iter;
    cp.nredo = kp.n_init;
    cp.seed = 1234;
    cp.max_points_per_centroid = 1 << 30;  // use every point, as we do
    faiss::Clustering fc(static_cast<int>(c.d), c.k, cp);
    faiss::IndexFlatL2 index(static_cast<faiss::Index::idx_t>(c.d));
    const double fs_s = seconds_of([&] { fc.train(static_cast<faiss::Index::idx_t>(c.n), x.data(), index); }, 1);
    std::vector<faiss::Index::idx_t> lab(c.n);
    std::vector<float> dist(c.n);
    index.search(static_cast<faiss::Index::idx_t>(c.n), x.data(), 1, dist.data(), lab.data());
    double fin = 0;
    for (float v : dist) fin += v;
    row(std::string("  FAISS 1.7.3 Clustering (same niter, nredo)"), fmt("%.2f s", fs_s) + fmt(", inertia %.4g", fin),
        fmt("ours %.2fx faster", fs_s / s) + fmt(", inertia %+.2f%%", 100 * (r.inertia / fin - 1)));
    g_out["kmeans"][c.what]["faiss_s"] = fs_s;
    g_out["kmeans"][c.what]["faiss_inertia"] = fin;
#endif
  }

  // The segment pipeline per frame, by stage, for each backbone available.
  {
    const int frames = quick ? 10 : 40;
    DemoVideo v = render_demo_video((tmp / "pipe").string(), frames, 640, 480, 11);
    std::vector<std::pair<std::string, std::string>> bbs = {{"color", ""}};
    if (fs::exists(mnv2)) {
      bbs.push_back({"mobilenetv2", mnv2});
      bbs.push_back({"mobilenetv2 --online", mnv2});
    }
    bbs.push_back({"dinov2 (ViT-S/14, random weights)", vits_path});
    if (fs::exists(vitb_path)) bbs.push_back({"dinov2 (ViT-B/14 518^2, random weights)", vitb_path});
    for (const auto& bb0 : bbs) {
      const bool on = bb0.first.find("--online") != std::string::npos;
      if (bb0.first.rfind("dinov2", 0) == 0 && quick) continue;
      const std::pair<std::string, std::string> bb = {bb0.first.substr(0, bb0.first.find(' ')), bb0.second};
      SegmentJob job;
      job.online = on;
      if (on) job.params.window = 10;
      job.input = v.frames_dir;
      job.outdir = (tmp / ("pipe_out_" + bb.first)).string();
      job.backbone.name = bb.first;
      job.backbone.weights = bb.second;
      job.params.threads = nt;
      if (bb0.first.find("518") != std::string::npos) job.params.superpixels.size = 518;
      auto t0 = Clock::now();
      SegmentSummary s = run_segment(job);
      const double total = std::chrono::duration<double>(Clock::now() - t0).count();
      std::ifstream in(job.outdir + "/run.json");
      nlohmann::json rj = nlohmann::json::parse(in);
      const auto& t = rj["timings_s"];
      std::string stages;
      for (const char* k : {"decode", "superpixels", "features", "pooling", "local_clustering", "global_clustering", "paint"})
        stages += std::string(k).substr(0, 5) + fmt(" %.0f ", 1e3 * t[k].get<double>() / frames);
      row("segment, " + bb0.first + ", " + std::to_string(frames) + " frames 640x480 -> " +
              std::to_string(job.params.superpixels.size) + "^2",
          fmt("%.2f frames/s", s.frames / total), "ms/frame: " + stages);
      g_out["pipeline"][bb0.first] = {{"fps", s.frames / total}, {"timings_s", t}};
    }
  }

  bench_cli(tmp, cli, mnv2, nt, quick);

  bench_rss(tmp, cli, nt, quick);
  bench_bags(tmp, argv[0]);
  bench_png_frames();
  bench_videos(tmp);
  bench_mpi(tmp, cli, mnv2, argv[0], quick);
  // Peak RSS of `features` with ViT-B at 518^2 (it reports its own VmHWM).
  if (!cli.empty() && fs::exists(vitb_path)) {
    const std::string frame = (tmp / "vitb.png").string(), log = (tmp / "vitb_rss.txt").string();
    cv::imwrite(frame, test_frame(518));
    const std::string cmd = cli + " features " + frame + " --backbone dinov2 --weights " + vitb_path + " -o " +
                            (tmp / "vitb.npy").string() + " > " + log + " 2>&1";
    const int rc = std::system(cmd.c_str());
    std::ifstream in(log);
    std::string line, rss = "failed";
    while (std::getline(in, line))
      if (line.find("peak RSS") != std::string::npos) rss = line.substr(line.find("peak RSS"));
    row("peak RSS, features, ViT-B/14 518^2 (auto precision)", rc == 0 ? rss : "failed", "target <= 800 MB");
  }
  fs::remove(vitb_path);
  fs::remove(vits_path);
  if (!json_out.empty()) std::ofstream(json_out) << g_out.dump(2) << "\n";
  return 0;
}

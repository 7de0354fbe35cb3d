// Video files: frame-exact seek against reading in order, on videos written by the ffmpeg tool.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <numeric>
#include <random>
#include <utility>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/videoio.hpp>

#include "frontier_seg/error.hpp"
#include "io/frame_source.hpp"
#include "io/video_source.hpp"
#include "test_util.hpp"

using namespace frontier_seg;

namespace {

struct Clip {
  std::string file, args;
  int gop;        // frames between keyframes (0: not checked)
  bool indexed;   // the packet index must be usable
  std::string more_inputs = "";  // e.g. an audio track muxed beside the video
};

// 40 frames of ffmpeg's moving test pattern, so every frame differs from its neighbours.
// vfr.* drop every 5th frame and keep the gaps in their timestamps: a seek that turns a frame
// number into a time from the frame rate lands on the wrong frame there, and the Matroska one
// states no frame count (its duration x rate says 50; the packets say 40).
const std::vector<Clip>& clips() {
  static const std::vector<Clip> c = {
      {"h264_bframes.mp4", "-c:v libx264 -g 7 -bf 3 -pix_fmt yuv420p", 7, true},
      {"h264_open_gop.mp4", "-c:v libx264 -g 8 -bf 2 -x264-params open-gop=1 -pix_fmt yuv420p", 0, true},
      {"h264_closed.mkv", "-c:v libx264 -g 6 -bf 2 -pix_fmt yuv420p", 6, true},
      {"vfr.mkv", "-vf select='not(eq(mod(n\\,5)\\,3))' -fps_mode vfr -c:v libx264 -g 5 -bf 1 -pix_fmt yuv420p", 5, true},
      {"vfr.mp4", "-vf select='not(eq(mod(n\\,5)\\,3))' -fps_mode vfr -c:v libx264 -g 5 -bf 1 -pix_fmt yuv420p", 5, true},
      {"mpeg2.ts", "-c:v mpeg2video -g 6 -bf 2 -q:v 4", 0, true},
      {"mjpeg.avi", "-c:v mjpeg -q:v 3 -pix_fmt yuvj420p", 1, true},
      {"vp9.webm", "-c:v libvpx-vp9 -g 6 -deadline realtime -cpu-used 8 -b:v 200k", 6, true},
      {"hevc.mp4", "-c:v libx265 -g 6 -bf 2 -x265-params log-level=none -pix_fmt yuv420p", 6, true},
      {"h264_10bit.mkv", "-c:v libx264 -g 6 -bf 2 -pix_fmt yuv420p10le", 6, true},
      {"with_audio.mp4", "-c:v libx264 -g 6 -bf 2 -pix_fmt yuv420p -c:a aac -shortest", 6, true,
       "-f lavfi -i sine=frequency=440:sample_rate=48000"},
      // An elementary stream: no timestamps, no count, no duration — frames are counted as they
      // decode, a seek decodes from the start, the size is the packets' count.
      {"raw.h264", "-c:v libx264 -g 6 -bf 2 -pix_fmt yuv420p", 0, false},
  };
  return c;
}

std::string write_clip(const fst::TempDir& t, const Clip& c) {
  const std::string out = t / c.file;
  if (std::filesystem::exists(out)) return out;
  const std::string cmd = "ffmpeg -nostdin -hide_banner -loglevel error -y -f lavfi -i testsrc2=size=96x64:rate=25 " + c.more_inputs +
                          " -frames:v 40 " + c.args + " '" + out + "'";
  if (std::system(cmd.c_str()) != 0) ADD_FAILURE() << "writing the video fixture failed (scripts/setup.sh installs ffmpeg): " << cmd;
  return out;
}

// The clips are written once per test process and shared by the tests that only read them.
const fst::TempDir& clip_dir() {
  static const fst::TempDir t;
  return t;
}

struct Frame {
  cv::Mat bgr;
  FrameRef ref;
};

std::vector<Frame> read_in_order(const std::string& path, int stride) {
  auto src = FrameSource::open(path, stride);
  std::vector<Frame> out;
  Frame f;
  while (src->next(f.bgr, f.ref)) out.push_back({f.bgr.clone(), f.ref});
  return out;
}

void expect_same(const Frame& want, const cv::Mat& bgr, const FrameRef& ref, const std::string& what) {
  ASSERT_FALSE(bgr.empty()) << what;
  ASSERT_EQ(bgr.size(), want.bgr.size()) << what;
  EXPECT_EQ(cv::norm(bgr, want.bgr, cv::NORM_INF), 0.0) << what;
  EXPECT_EQ(ref.index, want.ref.index) << what;
  EXPECT_EQ(ref.input, want.ref.input) << what;
  EXPECT_EQ(ref.name, want.ref.name) << what;
}

}  // namespace

TEST(VideoSource, SeekLandsOnTheFrameReadingInOrderReaches) {
  const fst::TempDir& t = clip_dir();
  for (const Clip& c : clips()) {
    const std::string path = write_clip(t, c);
    for (int stride : {1, 3}) {
      const auto all = read_in_order(path, stride);
      const std::size_t n = all.size();
      const std::size_t expect_n = (40u + stride - 1) / stride;
      ASSERT_EQ(n, expect_n) << c.file;
      std::vector<std::size_t> order(n);
      std::iota(order.begin(), order.end(), 0);
      std::reverse(order.begin(), order.end());  // backwards: a jump each time
      if (stride == 1) {  // then every other frame forwards, and a shuffled order
        for (std::size_t i = 0; i < n; i += 2) order.push_back(i);
        std::vector<std::size_t> shuffled(n);
        std::iota(shuffled.begin(), shuffled.end(), 0);
        std::shuffle(shuffled.begin(), shuffled.end(), std::mt19937(7));
        order.insert(order.end(), shuffled.begin(), shuffled.end());
      }
      VideoFileSource v(path, stride);
      cv::Mat bgr;
      FrameRef ref;
      for (std::size_t i : order) {
        const std::string what = c.file + " stride " + std::to_string(stride) + " frame " + std::to_string(i);
        ASSERT_TRUE(v.seek(i)) << what;
        ASSERT_TRUE(v.next(bgr, ref)) << what;
        expect_same(all[i], bgr, ref, what);
        if (i + 1 < n) {  // and reading goes on from there
          ASSERT_TRUE(v.next(bgr, ref)) << what;
          expect_same(all[i + 1], bgr, ref, what + " then the next");
        }
      }
      EXPECT_EQ(v.indexed(), c.indexed) << c.file;
      EXPECT_EQ(VideoFileSource(path, stride).exact_size(), c.indexed ? n : 0) << c.file;
      EXPECT_EQ(VideoFileSource(path, stride).size_hint(), n) << c.file;
      EXPECT_TRUE(v.seek(n)) << c.file;  // the end: nothing more to read
      EXPECT_FALSE(v.next(bgr, ref)) << c.file;
      EXPECT_FALSE(v.seek(n + 1)) << c.file;
      ASSERT_TRUE(v.seek(0));
      ASSERT_TRUE(v.next(bgr, ref));
      expect_same(all[0], bgr, ref, c.file + " back to the start after the end");
    }
  }
}

TEST(VideoSource, SeekDecodesOnlyFromTheKeyframeBeforeTheTarget) {
  const fst::TempDir& t = clip_dir();
  for (const Clip& c : clips()) {
    if (c.gop == 0) continue;
    const std::string path = write_clip(t, c);
    const std::size_t n = read_in_order(path, 1).size();
    for (std::size_t target : {n - 1, n / 2, std::size_t{3}}) {
      VideoFileSource v(path, 1);
      ASSERT_TRUE(v.seek(target));
      cv::Mat bgr;
      FrameRef ref;
      ASSERT_TRUE(v.next(bgr, ref));
      // Up to a GOP's frames before the target, plus the target; never the frames before the GOP.
      EXPECT_LE(v.frames_decoded(), static_cast<std::size_t>(c.gop) + 1) << c.file << " frame " << target;
    }
  }
}

TEST(VideoSource, PixelsMatchOpenCvsDecoding) {
  const fst::TempDir& t = clip_dir();
  for (const Clip& c : clips()) {
    const std::string path = write_clip(t, c);
    const auto ours = read_in_order(path, 1);
    cv::VideoCapture cap(path, cv::CAP_FFMPEG);
    ASSERT_TRUE(cap.isOpened()) << c.file;
    std::size_t i = 0;
    for (cv::Mat f; cap.read(f) && i < ours.size(); ++i) {
      ASSERT_EQ(f.size(), ours[i].bgr.size()) << c.file;
      // The same decoder; the colour conversion may round differently, never swap channels.
      EXPECT_LT(cv::norm(f, ours[i].bgr, cv::NORM_L1) / static_cast<double>(f.total() * 3), 1.0) << c.file << " frame " << i;
    }
    EXPECT_EQ(i, ours.size()) << c.file;
  }
}

TEST(VideoSource, NotAVideoNamesTheFile) {
  fst::TempDir t;
  const std::string junk = t / "junk.mp4";
  { std::FILE* f = std::fopen(junk.c_str(), "wb"); std::fputs("not a video", f); std::fclose(f); }
  try {
    VideoFileSource v(junk, 1);
    FAIL() << "opened junk";
  } catch (const Error& e) {
    EXPECT_EQ(e.file(), junk);
    EXPECT_NE(std::string(e.problem()).find("video"), std::string::npos) << e.problem();
  }
}

// A packet that decodes to no frame: an MJPEG AVI (ffmpeg) with one JPEG's bytes zeroed. Frames
// keep their numbers by the packet index, the missing one is reported as a frame that does not
// decode, and reading goes on with the next; seeking around it lands where reading does.
TEST(VideoSource, ADamagedPacketIsAGapNamedAsABadFrame) {
  fst::TempDir t;
  const std::string path = write_clip(t, {"damaged.avi", "-c:v mjpeg -q:v 3 -pix_fmt yuvj420p", 1, true});
  {
    std::FILE* f = std::fopen(path.c_str(), "r+b");
    ASSERT_NE(f, nullptr);
    std::vector<unsigned char> d;
    for (int c; (c = std::fgetc(f)) != EOF;) d.push_back(static_cast<unsigned char>(c));
    std::vector<std::size_t> soi;
    for (std::size_t i = 0; i + 2 < d.size(); ++i)
      if (d[i] == 0xFF && d[i + 1] == 0xD8 && d[i + 2] == 0xFF) soi.push_back(i);
    ASSERT_EQ(soi.size(), 40u);
    std::fill(d.begin() + static_cast<long>(soi[14]), d.begin() + static_cast<long>(soi[15] - 8), 0);  // the AVI chunk header stays
    std::rewind(f);
    std::fwrite(d.data(), 1, d.size(), f);
    std::fclose(f);
  }
  VideoFileSource v(path, 1);
  EXPECT_TRUE(v.indexed());
  EXPECT_EQ(v.exact_size(), 40u);
  std::vector<Frame> all(40);
  cv::Mat bgr;
  FrameRef ref;
  for (std::size_t i = 0; i < 40; ++i) {
    if (i == 14) {
      try {
        v.next(bgr, ref);
        FAIL() << "frame 14 decoded";
      } catch (const Error& e) {
        EXPECT_EQ(e.file(), path + "#14");
        EXPECT_NE(e.problem().find("does not decode"), std::string::npos) << e.problem();
      }
      continue;
    }
    ASSERT_TRUE(v.next(bgr, ref)) << i;
    EXPECT_EQ(ref.index, i);
    all[i] = {bgr.clone(), ref};
  }
  EXPECT_FALSE(v.next(bgr, ref));
  for (std::size_t i : {std::size_t{20}, std::size_t{15}, std::size_t{13}, std::size_t{3}, std::size_t{39}}) {
    ASSERT_TRUE(v.seek(i));
    ASSERT_TRUE(v.next(bgr, ref));
    expect_same(all[i], bgr, ref, "damaged.avi frame " + std::to_string(i));
  }
  ASSERT_TRUE(v.seek(14));
  EXPECT_THROW(v.next(bgr, ref), Error);
  ASSERT_TRUE(v.next(bgr, ref));
  expect_same(all[15], bgr, ref, "damaged.avi: after the gap");
  // Stride 3 does not keep frame 14: no gap to report, 14 frames.
  VideoFileSource s3(path, 3);
  std::size_t n3 = 0;
  while (s3.next(bgr, ref)) ++n3;
  EXPECT_EQ(n3, 14u);
}

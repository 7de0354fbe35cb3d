// Bag readers and writer: every image encoding against its known picture (fixtures written by
// @mcap/core, tests/fixtures/bags), chunk merging in log-time order and laziness, CDR in both
// byte orders, and our MCAP writer read back by our reader indexed and streamed.
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>

#include "frontier_seg/error.hpp"
#include "io/atomic_file.hpp"
#include "io/bag/bag_reader.hpp"
#include "io/bag/mcap.hpp"
#include "io/bag/ros_image.hpp"
#include "io/frame_source.hpp"
#include "test_util.hpp"

using namespace frontier_seg;
using namespace frontier_seg::bag;
namespace fs = std::filesystem;

namespace {

// The fixtures, written once per test binary by the independent writers.
const std::string& fixtures() {
  static const std::string path = fst::write_fixtures("bash " FS_SOURCE_DIR "/tests/fixtures/bags/make_all.sh {OUT} 4 64 48 >/dev/null", "bag");
  return path;
}

cv::Vec3b at(const cv::Mat& m, int x, int y) { return m.at<cv::Vec3b>(y, x); }

}  // namespace

TEST(Bags, EveryEncodingDecodesToItsPicture) {
  const std::string bag = fixtures() + "/encodings.mcap";
  const nlohmann::json blocks = nlohmann::json::parse(read_file(fixtures() + "/blocks.json"));
  const int w = blocks["width"], h = blocks["height"];
  // Quadrant centres, away from the edges where demosaicing mixes colours.
  const cv::Point centres[4] = {{w / 4, h / 4}, {3 * w / 4, h / 4}, {w / 4, 3 * h / 4}, {3 * w / 4, 3 * h / 4}};
  for (const char* enc : {"rgb8", "bgr8", "rgba8", "bgra8", "mono8", "mono16", "mono16be", "bayer_rggb8", "bayer_bggr8",
                          "bayer_gbrg8", "bayer_grbg8", "yuv422", "yuv422_yuy2"}) {
    SCOPED_TRACE(enc);
    auto src = FrameSource::open(bag, 1, std::string("/enc/") + enc);
    cv::Mat bgr;
    FrameRef ref;
    ASSERT_TRUE(src->next(bgr, ref));
    ASSERT_EQ(bgr.type(), CV_8UC3);
    ASSERT_EQ(bgr.cols, w);
    ASSERT_EQ(bgr.rows, h);
    const bool mono = std::string(enc).rfind("mono", 0) == 0;
    for (int q = 0; q < 4; ++q) {
      const auto& rgb = blocks["quadrants_rgb"][q];
      const int r = rgb[0], g = rgb[1], b = rgb[2];
      const cv::Vec3b want = mono ? cv::Vec3b(g, g, g) : cv::Vec3b(b, g, r);
      const cv::Vec3b got = at(bgr, centres[q].x, centres[q].y);
      if (std::string(enc).rfind("yuv", 0) == 0) {
        // YUV rounds each colour through 8-bit Y, U and V: within 3 levels.
        for (int ch = 0; ch < 3; ++ch) EXPECT_NEAR(got[ch], want[ch], 3) << "quadrant " << q << " channel " << ch;
      } else {
        EXPECT_EQ(got, want) << "quadrant " << q;
      }
    }
    EXPECT_EQ(ref.frame_id, "blocks");
    EXPECT_EQ(ref.stamp_ns, 100LL * 1000000000LL);
    EXPECT_FALSE(src->next(bgr, ref));
  }
}

TEST(Bags, ChunkMergerYieldsLogTimeOrderLoadingChunksOnlyWhenDue) {
  // Three chunks; the second overlaps the first in time, the third starts after both end.
  std::vector<std::vector<std::uint64_t>> times = {{10, 30, 50}, {20, 40, 60}, {100, 110}};
  std::vector<int> loaded;
  std::vector<ChunkMerger::Chunk> chunks;
  for (int c = 2; c >= 0; --c)  // given out of order: the merger sorts by start time
    chunks.push_back({times[c][0], [&, c] {
                        loaded.push_back(c);
                        std::vector<BagMessage> ms;
                        for (auto it = times[c].rbegin(); it != times[c].rend(); ++it) {  // unsorted inside too
                          BagMessage m;
                          m.log_time = *it;
                          ms.push_back(m);
                        }
                        return ms;
                      }});
  ChunkMerger merger;
  merger.reset(std::move(chunks));
  std::vector<std::uint64_t> got;
  BagMessage m;
  while (merger.next(m)) {
    got.push_back(m.log_time);
    if (m.log_time == 60) {
      EXPECT_EQ(loaded.size(), 2u) << "the third chunk was loaded before it was due";
    }
  }
  EXPECT_EQ(got, (std::vector<std::uint64_t>{10, 20, 30, 40, 50, 60, 100, 110}));
  EXPECT_EQ(loaded, (std::vector<int>{0, 1, 2}));
}

TEST(Bags, ChunkMergerSkipsWholeChunksByTheirCountsOnlyWhereOrderAllows) {
  // a: alone, count known -> passed unread; b overlaps c -> both loaded; d: count unknown -> loaded.
  std::vector<std::vector<std::uint64_t>> times = {{10, 20, 30}, {40, 50}, {45, 60}, {100, 110}, {200, 210}};
  std::vector<int> loaded;
  auto make = [&] {
    std::vector<ChunkMerger::Chunk> chunks;
    for (int c = 0; c < 5; ++c)
      chunks.push_back({times[c][0],
                        [&, c] {
                          loaded.push_back(c);
                          std::vector<BagMessage> ms;
                          for (std::uint64_t t : times[c]) {
                            BagMessage m;
                            m.log_time = t;
                            ms.push_back(m);
                          }
                          return ms;
                        },
                        times[c].back(), [&, c]() -> std::int64_t { return c == 3 ? -1 : static_cast<std::int64_t>(times[c].size()); }});
    return chunks;
  };
  ChunkMerger merger;
  merger.reset(make());
  BagMessage m;
  EXPECT_EQ(merger.skip(4), 4u);  // a unread, then 40 from b
  ASSERT_TRUE(merger.next(m));
  EXPECT_EQ(m.log_time, 45u);
  EXPECT_EQ(loaded, (std::vector<int>{1, 2}));
  EXPECT_EQ(merger.skip(2), 2u);  // 50, 60
  EXPECT_EQ(merger.skip(2), 2u);  // d has no count: loaded, 100 and 110 passed
  ASSERT_TRUE(merger.next(m));
  EXPECT_EQ(m.log_time, 200u);
  EXPECT_EQ(loaded, (std::vector<int>{1, 2, 3, 4}));
  EXPECT_EQ(merger.skip(5), 1u);  // only 210 was left
  EXPECT_FALSE(merger.next(m));
  // A skip that would end inside an unread chunk loads it and stops at the right message.
  loaded.clear();
  merger.reset(make());
  EXPECT_EQ(merger.skip(2), 2u);
  ASSERT_TRUE(merger.next(m));
  EXPECT_EQ(m.log_time, 30u);
  EXPECT_EQ(loaded, (std::vector<int>{0}));
}

TEST(Bags, SeekLandsWhereReadingInOrderArrivesInEveryIndexedBag) {
  // 12 frames, several chunks per bag (independent writers), every stride a rank may use.
  static fst::TempDir dir;
  const std::string fx = dir / "fx";
  const std::string cmd = "bash " FS_SOURCE_DIR "/tests/fixtures/bags/make_all.sh '" + fx + "' 12 32 24 >/dev/null";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  const std::vector<std::pair<std::string, std::string>> bags = {
      {"ros1_none.bag", "/camera/image_raw"},   {"ros1_bz2.bag", "/camera/image/compressed"},
      {"ros1_lz4.bag", "/camera/image_raw"},    {"chunked.mcap", ""},
      {"rgb8_zstd.mcap", ""},                   {"shuffled.mcap", ""},
      {"multi.mcap", "/right/image/compressed"}, {"split_mcap", ""},
      {"humble.db3", "/camera/image_raw"},      {"split_db3", "/camera/image_raw"}};
  for (const auto& [name, topic] : bags)
    for (int stride : {1, 2, 5}) {
      SCOPED_TRACE(name + " --stride " + std::to_string(stride));
      std::vector<cv::Mat> frames;
      std::vector<FrameRef> refs;
      auto seq = FrameSource::open(fx + "/" + name, stride, topic);
      cv::Mat bgr;
      FrameRef ref;
      while (seq->next(bgr, ref)) {
        frames.push_back(bgr.clone());
        refs.push_back(ref);
      }
      const std::size_t n = frames.size();
      ASSERT_EQ(n, (12u + stride - 1) / stride);
      auto src = FrameSource::open(fx + "/" + name, stride, topic);
      std::vector<std::size_t> order;
      for (std::size_t i = n; i-- > 0;) order.push_back(i);  // backwards: every seek starts over
      for (std::size_t i = 0; i < n; i += 2) order.push_back(i);
      for (std::size_t i : order) {
        ASSERT_TRUE(src->seek(i)) << i;
        for (std::size_t j = i; j < std::min(n, i + 2); ++j) {  // and reading goes on from there
          ASSERT_TRUE(src->next(bgr, ref)) << j;
          EXPECT_EQ(ref.index, j);
          EXPECT_EQ(ref.input, refs[j].input);
          EXPECT_EQ(ref.name, refs[j].name);
          EXPECT_EQ(ref.message_index, refs[j].message_index);
          EXPECT_EQ(ref.stamp_ns, refs[j].stamp_ns);
          EXPECT_EQ(ref.frame_id, refs[j].frame_id);
          ASSERT_EQ(bgr.size(), frames[j].size());
          EXPECT_EQ(cv::norm(bgr, frames[j], cv::NORM_INF), 0.0) << j;
        }
      }
      EXPECT_TRUE(src->seek(n));  // the end: next() says so
      EXPECT_FALSE(src->next(bgr, ref));
      EXPECT_FALSE(src->seek(n + 1));
    }
  // Without an index nothing tells where a message lies: such bags are read in order.
  EXPECT_FALSE(FrameSource::open(fx + "/ros1_unindexed.bag", 1, "/camera/image_raw")->seek(0));
  EXPECT_FALSE(FrameSource::open(fx + "/rgb8_nosummary.mcap", 1, "")->seek(0));
}

TEST(Bags, CdrInBothByteOrders) {
  // sensor_msgs/msg/Image, 2x1 mono8, written by hand in big-endian CDR (encapsulation 00 00).
  const std::uint8_t be[] = {0x00, 0x00, 0x00, 0x00,               // CDR_BE
                             0x00, 0x00, 0x00, 0x07,               // stamp.sec = 7
                             0x00, 0x00, 0x00, 0x09,               // stamp.nanosec = 9
                             0x00, 0x00, 0x00, 0x02, 'c', 0x00,    // frame_id "c"
                             0x00, 0x00,                           // align to 4
                             0x00, 0x00, 0x00, 0x01,               // height
                             0x00, 0x00, 0x00, 0x02,               // width
                             0x00, 0x00, 0x00, 0x06, 'm', 'o', 'n', 'o', '8', 0x00,
                             0x00,                                 // is_bigendian
                             0x00,                                 // align to 4
                             0x00, 0x00, 0x00, 0x02,               // step
                             0x00, 0x00, 0x00, 0x02, 0x11, 0x22};  // data
  const ImageMsg m = decode_cdr(ImageKind::Raw, be, sizeof be, "be");
  EXPECT_EQ(m.stamp_ns, 7000000009LL);
  EXPECT_EQ(m.frame_id, "c");
  EXPECT_EQ(m.width, 2u);
  EXPECT_EQ(m.encoding, "mono8");
  ASSERT_EQ(m.size, 2u);
  EXPECT_EQ(m.data[1], 0x22);
  const std::uint8_t pixels[2] = {0x11, 0x22};
  const Bytes le = encode_cdr_image(7000000009LL, "c", 1, 2, "mono8", 2, pixels, 2);
  const ImageMsg m2 = decode_cdr(ImageKind::Raw, le.data(), le.size(), "le");
  EXPECT_EQ(m2.stamp_ns, m.stamp_ns);
  EXPECT_EQ(m2.frame_id, m.frame_id);
  EXPECT_EQ(m2.step, m.step);
  EXPECT_EQ(std::vector<std::uint8_t>(m2.data, m2.data + m2.size), std::vector<std::uint8_t>(m.data, m.data + m.size));
  // Every cut of the message is an error, never a read past its end.
  for (std::size_t n = 0; n < sizeof be; ++n) EXPECT_THROW(decode_cdr(ImageKind::Raw, be, n, "cut"), Error) << n;
}

TEST(Bags, Mono16AtAnOddStep) {
  // 2x2 mono16, rows of 5 bytes (one padding byte): found by fuzz_db3_message.
  const std::uint8_t px[10] = {0x00, 0x10, 0x00, 0x20, 0xee, 0x00, 0x30, 0x00, 0x40, 0xee};
  ImageMsg m;
  m.kind = ImageKind::Raw;
  m.width = m.height = 2;
  m.step = 5;
  m.encoding = "mono16";
  m.data = px;
  m.size = sizeof px;
  const cv::Mat bgr = to_bgr(m, "odd");
  ASSERT_EQ(bgr.size(), cv::Size(2, 2));
  EXPECT_EQ(bgr.at<cv::Vec3b>(0, 1), cv::Vec3b(0x20, 0x20, 0x20));
  EXPECT_EQ(bgr.at<cv::Vec3b>(1, 0), cv::Vec3b(0x30, 0x30, 0x30));
}

TEST(Bags, OurMcapReadsBackIndexedAndStreamed) {
  fst::TempDir t;
  const std::string path = t / "out.mcap";
  std::vector<Bytes> sent;
  {
    McapWriter w(path, 1000);  // small chunks: several of them
    const std::uint16_t s = w.add_schema("sensor_msgs/msg/Image", ros2msg_image_schema());
    const std::uint16_t a = w.add_channel(s, "/a"), b = w.add_channel(s, "/b");
    for (int i = 0; i < 20; ++i) {
      std::vector<std::uint8_t> px(300, static_cast<std::uint8_t>(i));
      sent.push_back(encode_cdr_image(i, "f", 10, 10, "rgb8", 30, px.data(), px.size()));
      w.write(i % 3 == 0 ? b : a, 1000 + i, 1000 + i, sent.back());
    }
    w.close();
  }
  EXPECT_FALSE(fs::exists(path + ".tmp"));
  auto check = [&](BagReader& r, const char* how) {
    SCOPED_TRACE(how);
    const auto topics = r.topics();
    ASSERT_EQ(topics.size(), 2u);
    EXPECT_EQ(topics[0].name, "/a");
    EXPECT_EQ(topics[0].count, 13u);
    EXPECT_EQ(topics[1].count, 7u);
    EXPECT_EQ(topics[0].type, "sensor_msgs/msg/Image");
    r.select("/b");
    BagMessage m;
    for (int i = 0; i < 20; i += 3) {
      ASSERT_TRUE(r.next(m));
      EXPECT_EQ(m.log_time, 1000u + i);
      EXPECT_EQ(Bytes(m.data, m.data + m.size), sent[i]);
    }
    EXPECT_FALSE(r.next(m));
  };
  auto indexed = open_bag(path);
  check(*indexed, "indexed");
  // The same file with its summary and footer cut off (a recorder that died): read by streaming.
  const std::string bytes = read_file(path);
  const std::size_t data_end = bytes.find(std::string("\x0f\x04\0\0\0\0\0\0\0", 9));
  ASSERT_NE(data_end, std::string::npos);
  write_text_atomic(t / "cut.mcap", bytes.substr(0, data_end));
  auto streamed = open_bag(t / "cut.mcap");
  check(*streamed, "streamed");
}

TEST(Bags, CompressedImageStatingAHugeSizeIsRefusedBeforeDecoding) {
  // A JPEG frame header claiming 30000 x 30000 (found by fuzz_db3_message: the decoder allocated
  // 2.2 GB for such a header) and a PNG IHDR claiming 2^20 x 2^20.
  const std::vector<std::uint8_t> jpeg = {0xFF, 0xD8, 0xFF, 0xE0, 0x00, 0x04, 0x00, 0x00, 0xFF, 0xC0, 0x00, 0x11, 0x08,
                                          0x75, 0x30, 0x75, 0x30, 0x03, 0x01, 0x22, 0x00, 0x02, 0x11, 0x01, 0x03, 0x11, 0x01};
  const std::vector<std::uint8_t> png = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n', 0, 0, 0, 13, 'I', 'H', 'D', 'R',
                                   0, 0x10, 0, 0, 0, 0x10, 0, 0, 8, 2, 0, 0, 0};
  for (const auto* bytes : {&jpeg, &png}) {
    ImageMsg m;
    m.kind = ImageKind::Compressed;
    m.encoding = bytes == &jpeg ? "jpeg" : "png";
    m.data = bytes->data();
    m.size = bytes->size();
    try {
      to_bgr(m, "bag#/cam#3");
      FAIL() << m.encoding << " accepted";
    } catch (const Error& e) {
      EXPECT_EQ(e.file(), "bag#/cam#3");
      EXPECT_NE(std::string(e.what()).find("implausible size"), std::string::npos) << e.what();
    }
    EXPECT_EQ(image_size(m), cv::Size()) << "info shows such a frame as unreadable";
  }
  // A stream without a JPEG or PNG header is refused too.
  const std::vector<std::uint8_t> junk = {1, 2, 3, 4, 5, 6};
  ImageMsg m;
  m.kind = ImageKind::Compressed;
  m.encoding = "jpeg";
  m.data = junk.data();
  m.size = junk.size();
  EXPECT_THROW(to_bgr(m, "x"), Error);
}

TEST(Bags, YuvOfAnOddWidthIsRefusedNamingTheFrame) {
  // Two pixels share four bytes (U Y V Y): an odd width has no layout; OpenCV would assert.
  const std::vector<std::uint8_t> bytes(3 * 2 * 2, 128);
  ImageMsg m;
  m.kind = ImageKind::Raw;
  m.encoding = "yuv422";
  m.width = 3;
  m.height = 2;
  m.step = 6;
  m.data = bytes.data();
  m.size = bytes.size();
  try {
    to_bgr(m, "bag#/cam#0");
    FAIL() << "odd width accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.file(), "bag#/cam#0");
    EXPECT_NE(std::string(e.what()).find("width 3 is odd"), std::string::npos) << e.what();
  }
  m.width = 2;
  m.step = 4;
  m.size = 8;
  const cv::Mat bgr = to_bgr(m, "bag#/cam#0");  // Y 128, no colour: mid grey
  ASSERT_EQ(bgr.size(), cv::Size(2, 2));
  EXPECT_NEAR(bgr.at<cv::Vec3b>(1, 1)[1], 130, 2);
}

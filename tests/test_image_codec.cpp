// The native PNG / JPEG codecs against OpenCV's (the test binary links imgcodecs): the same pixels
// as cv::imread / cv::imdecode for every file Pillow writes (tests/fixtures/images) and for real
// frames and label maps of ../shared, the same bytes as cv::imencode; which files take the native
// path; the rest through the OpenCV module with imread's result.
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <iterator>

#include <opencv2/imgcodecs.hpp>

#include "frontier_seg/error.hpp"
#include "io/image_codec.hpp"
#include "io/indexed_png.hpp"
#include "test_util.hpp"

using namespace frontier_seg;
namespace fs = std::filesystem;

namespace {

const std::string& fixtures() {
  static const std::string path =
      fst::write_fixtures("/usr/bin/python3 " FS_SOURCE_DIR "/tests/fixtures/images/make_images.py {OUT}", "image (python3-pil)");
  return path;
}

std::vector<std::uint8_t> bytes_of(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

bool same(const cv::Mat& a, const cv::Mat& b) {
  if (a.empty() || b.empty()) return a.empty() == b.empty();
  if (a.size() != b.size() || a.type() != b.type()) return false;
  cv::Mat d;
  cv::absdiff(a.reshape(1), b.reshape(1), d);
  return cv::countNonZero(d) == 0;
}

std::string describe(const cv::Mat& m) {
  return m.empty() ? "empty" : std::to_string(m.cols) + "x" + std::to_string(m.rows) + " type " + std::to_string(m.type());
}

// Every mode: read_image and decode_image give imread's / imdecode's Mat. Returns whether the
// native decoder took the file in `mode`.
bool check_file(const std::string& path, ImageRead mode) {
  const int flag = mode == ImageRead::color ? cv::IMREAD_COLOR : cv::IMREAD_UNCHANGED;
  const cv::Mat want = cv::imread(path, flag);
  const std::vector<std::uint8_t> b = bytes_of(path);
  const cv::Mat got = read_image(path, mode), got_mem = decode_image(b.data(), b.size(), mode);
  const cv::Mat want_mem = b.empty() ? cv::Mat() : cv::imdecode(b, flag);
  EXPECT_TRUE(same(got, want)) << path << " mode " << flag << ": ours " << describe(got) << ", imread " << describe(want);
  // A truncated JPEG: ours decodes memory as imread decodes the file (image_codec.hpp).
  const bool truncated_jpeg = fs::path(path).filename() == "bad_truncated.jpg";
  if (truncated_jpeg) EXPECT_TRUE(same(got_mem, want)) << path;
  else EXPECT_TRUE(same(got_mem, want_mem)) << path << " mode " << flag << ": ours " << describe(got_mem) << ", imdecode " << describe(want_mem);
  cv::Mat native;
  return codec_detail::decode_native(b.data(), b.size(), mode, native) == codec_detail::Native::decoded;
}

}  // namespace

TEST(ImageCodec, EveryFixtureDecodesAsOpenCvDoes) {
  std::vector<std::string> files;
  for (const auto& e : fs::directory_iterator(fixtures())) files.push_back(e.path().string());
  std::sort(files.begin(), files.end());
  ASSERT_GE(files.size(), 30u);
  int native = 0;
  for (const std::string& f : files) {
    const std::string name = fs::path(f).filename().string();
    for (const ImageRead mode : {ImageRead::color, ImageRead::unchanged}) {
      const bool took = check_file(f, mode);
      native += took;
      // The fast path must carry what the tool reads: PNG and JPEG in both modes.
      const bool png = name.rfind("png_", 0) == 0 && name.find("exif") == std::string::npos;
      const bool jpeg = name.rfind("jpg_", 0) == 0 && name != "jpg_cmyk.jpg";
      if (png || jpeg) {
        EXPECT_TRUE(took) << name << " was left to OpenCV";
      }
      if (name.rfind("other_", 0) == 0 || name == "png_rgb8_exif6.png" || name == "jpg_cmyk.jpg") {
        EXPECT_FALSE(took) << name;
      }
    }
  }
  EXPECT_GE(native, 25);
}

TEST(ImageCodec, DamagedFilesDecodeAsImreadDoesWithoutPrinting) {
  // imread on these prints libpng's / libjpeg's messages; the library must not (the caller names
  // the file and the problem). Which of them decode at all is imread's answer (check_file above).
  int damaged = 0;
  for (const auto& e : fs::directory_iterator(fixtures())) {
    const std::string name = e.path().filename().string();
    if (name.rfind("bad_", 0) != 0) continue;
    ++damaged;
    const std::vector<std::uint8_t> b = bytes_of(e.path().string());
    for (const ImageRead mode : {ImageRead::color, ImageRead::unchanged}) {
      testing::internal::CaptureStderr();  // fd 2, where libpng's and libjpeg's default handlers print
      read_image(e.path().string(), mode);
      decode_image(b.data(), b.size(), mode);
      EXPECT_EQ(testing::internal::GetCapturedStderr(), "") << name;
    }
    for (const ImageRead mode : {ImageRead::color, ImageRead::unchanged}) {
      cv::Mat m;
      const codec_detail::Native got = codec_detail::decode_native(b.data(), b.size(), mode, m);
      if (name == "bad_truncated.jpg" || name == "bad_zeroed_scan.jpg") EXPECT_EQ(got, codec_detail::Native::decoded) << name;
      else EXPECT_EQ(got, codec_detail::Native::failed) << name;
    }
  }
  EXPECT_EQ(damaged, 6);
}

TEST(ImageCodec, AChunkLongerThanTheFileIsRefusedBeforeLibpngAllocatesIt) {
  // Pillow's palette PNG with an sPLT chunk spliced in after IHDR whose length field says
  // 0x73737373 bytes: libpng allocated that whole (1.9 GB) before finding the file too short
  // (fuzz_indexed_png). Both readers refuse it from the chunk table; the file as Pillow wrote it
  // still reads.
  std::vector<std::uint8_t> b = bytes_of(fixtures() + "/png_palette8.png");
  ASSERT_GT(b.size(), 33u);
  int w = 0, h = 0;
  EXPECT_FALSE(parse_png_indices(b.data(), b.size(), "pal.png", w, h, nullptr).empty());
  const std::uint8_t chunk[] = {0x73, 0x73, 0x73, 0x73, 's', 'P', 'L', 'T', 1, 2, 3, 4, 5, 6, 7, 8};
  b.insert(b.begin() + 33, std::begin(chunk), std::end(chunk));  // 8 signature + 25 IHDR
  try {
    parse_png_indices(b.data(), b.size(), "pal.png", w, h, nullptr);
    ADD_FAILURE() << "a chunk past the end was read";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("runs past the end of the file"), std::string::npos) << e.what();
  }
  cv::Mat m;
  EXPECT_EQ(codec_detail::decode_native(b.data(), b.size(), ImageRead::color, m), codec_detail::Native::failed);
  EXPECT_TRUE(decode_image(b.data(), b.size(), ImageRead::color).empty());
}

TEST(ImageCodec, ExifOrientationTurnsTheImageAsImreadDoes) {
  // The fixtures carry orientations 1-8: 5-8 swap width and height.
  for (int o = 1; o <= 8; ++o) {
    const cv::Mat m = read_image(fixtures() + "/jpg_exif" + std::to_string(o) + ".jpg", ImageRead::color);
    ASSERT_FALSE(m.empty());
    EXPECT_EQ(m.cols, o >= 5 ? 37 : 53) << "orientation " << o;
  }
  const cv::Mat raw = read_image(fixtures() + "/jpg_exif6.jpg", ImageRead::unchanged);
  EXPECT_EQ(raw.cols, 53) << "unchanged: no orientation";
}

TEST(ImageCodec, EncodesTheBytesOfImencode) {
  cv::RNG rng(11);
  std::vector<cv::Mat> images;
  for (const int type : {CV_8UC1, CV_8UC3, CV_8UC4, CV_16UC1, CV_16UC3, CV_16UC4}) {
    cv::Mat m(29, 41, type);
    rng.fill(m, cv::RNG::UNIFORM, 0, CV_MAT_DEPTH(type) == CV_8U ? 256 : 65536);
    images.push_back(m);
  }
  const std::vector<std::vector<int>> png_params = {
      {}, {cv::IMWRITE_PNG_COMPRESSION, 1, cv::IMWRITE_PNG_STRATEGY, cv::IMWRITE_PNG_STRATEGY_RLE}, {cv::IMWRITE_PNG_COMPRESSION, 9}};
  for (const cv::Mat& m : images)
    for (const auto& p : png_params) {
      std::vector<std::uint8_t> ours, theirs;
      ASSERT_TRUE(codec_detail::encode_native(".png", m, ours, p)) << "type " << m.type();
      ASSERT_TRUE(cv::imencode(".png", m, theirs, p));
      EXPECT_EQ(ours, theirs) << "PNG type " << m.type() << " with " << p.size() / 2 << " parameters";
    }
  for (const cv::Mat& m : images) {
    if (m.depth() != CV_8U || m.channels() == 4) continue;
    for (const std::vector<int>& p : {std::vector<int>{}, {cv::IMWRITE_JPEG_QUALITY, 90}, {cv::IMWRITE_JPEG_QUALITY, 88}, {cv::IMWRITE_JPEG_QUALITY, 10}}) {
      std::vector<std::uint8_t> ours, theirs;
      ASSERT_TRUE(codec_detail::encode_native(".jpg", m, ours, p));
      ASSERT_TRUE(cv::imencode(".jpg", m, theirs, p));
      EXPECT_EQ(ours, theirs) << "JPEG type " << m.type();
    }
  }
  // What the native encoders leave goes through the module, as cv::imencode.
  std::vector<std::uint8_t> ours, theirs;
  ASSERT_TRUE(encode_image(".bmp", images[1], ours));
  ASSERT_TRUE(cv::imencode(".bmp", images[1], theirs));
  EXPECT_EQ(ours, theirs);
  ASSERT_TRUE(encode_image(".jpg", images[1], ours, {cv::IMWRITE_JPEG_PROGRESSIVE, 1}));
  ASSERT_TRUE(cv::imencode(".jpg", images[1], theirs, {cv::IMWRITE_JPEG_PROGRESSIVE, 1}));
  EXPECT_EQ(ours, theirs);
}

TEST(ImageCodec, RealFramesAndLabelsOfTheSharedData) {
  FS_REQUIRE_SHARED("data");
  // A few files of every dataset and kind: frames in colour, label maps unchanged and in colour.
  int checked = 0;
  std::vector<std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(shared_path)) {
    const std::string ext = e.path().extension().string();
    if (e.is_regular_file() && (ext == ".png" || ext == ".jpg")) files.push_back(e.path().string());
  }
  std::sort(files.begin(), files.end());
  const std::size_t step = std::max<std::size_t>(1, files.size() / 60);
  for (std::size_t i = 0; i < files.size(); i += step) {
    EXPECT_TRUE(check_file(files[i], ImageRead::color)) << files[i] << " was left to OpenCV";
    check_file(files[i], ImageRead::unchanged);
    ++checked;
  }
  EXPECT_GE(checked, 10);
}

// The native PNG / JPEG codecs against OpenCV's (the test binary links imgcodecs): the same pixels
// as cv::imread / cv::imdecode for every file Pillow writes (tests/fixtures/images) and for real
// frames and label maps of ../shared, the same bytes as cv::imencode; which files take the native
// path; the rest through the OpenCV module with imread's result.
#include <gtest/gtest.h>

#include <png.h>
#include <zlib.h>

#include <algorithm>
#include <csetjmp>
#include <cstring>
#include <fstream>
#include <iterator>
#include <random>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "frontier_seg/error.hpp"
#include "io/image_codec.hpp"
#include "io/indexed_png.hpp"
#include "io/png_direct.hpp"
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

namespace {

// A PNG written by libpng itself with one filter (or libpng's adaptive choice) on every row and the
// IDAT stream cut into chunks of `idat_bytes`: the writer is not ours, and each row type and chunk
// split reaches the direct path.
std::vector<std::uint8_t> libpng_file(const cv::Mat& rgb_order, int filters, std::size_t idat_bytes, bool interlaced = false) {
  std::vector<std::uint8_t> out;
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png_create_info_struct(png);
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    return {};
  }
  png_set_write_fn(
      png, &out,
      [](png_structp p, png_bytep d, png_size_t n) {
        auto* v = static_cast<std::vector<std::uint8_t>*>(png_get_io_ptr(p));
        v->insert(v->end(), d, d + n);
      },
      nullptr);
  const int cn = rgb_order.channels();
  png_set_IHDR(png, info, static_cast<png_uint_32>(rgb_order.cols), static_cast<png_uint_32>(rgb_order.rows), 8,
               cn == 1 ? PNG_COLOR_TYPE_GRAY : cn == 3 ? PNG_COLOR_TYPE_RGB : PNG_COLOR_TYPE_RGB_ALPHA,
               interlaced ? PNG_INTERLACE_ADAM7 : PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_set_filter(png, PNG_FILTER_TYPE_BASE, filters);
  png_set_compression_buffer_size(png, idat_bytes);
  png_write_info(png, info);
  std::vector<png_bytep> rows(static_cast<std::size_t>(rgb_order.rows));
  for (int y = 0; y < rgb_order.rows; ++y) rows[static_cast<std::size_t>(y)] = const_cast<png_bytep>(rgb_order.ptr<png_byte>(y));
  png_write_image(png, rows.data());  // every Adam7 pass of an interlaced file
  png_write_end(png, info);
  png_destroy_write_struct(&png, &info);
  return out;
}

// The PNG specification's unfiltering, written from its text (9.2-9.4), byte by byte.
std::vector<std::uint8_t> unfilter_reference(int type, const std::vector<std::uint8_t>& in, const std::vector<std::uint8_t>& prev, int bpp) {
  std::vector<std::uint8_t> out(in.size());
  for (std::size_t i = 0; i < in.size(); ++i) {
    const int a = i >= static_cast<std::size_t>(bpp) ? out[i - bpp] : 0, b = prev[i], c = i >= static_cast<std::size_t>(bpp) ? prev[i - bpp] : 0;
    int pred = 0;
    if (type == 1) pred = a;
    if (type == 2) pred = b;
    if (type == 3) pred = (a + b) / 2;
    if (type == 4) {
      const int p = a + b - c, pa = std::abs(p - a), pb = std::abs(p - b), pc = std::abs(p - c);
      pred = pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
    }
    out[i] = static_cast<std::uint8_t>(in[i] + pred);
  }
  return out;
}

}  // namespace

TEST(ImageCodec, PngRowsUnfilterAsTheSpecificationSays) {
  std::mt19937 rng(5);
  for (int bpp = 1; bpp <= 8; ++bpp)
    for (const std::size_t pixels : {std::size_t{1}, std::size_t{2}, std::size_t{7}, std::size_t{333}})
      for (int type = 0; type <= 4; ++type) {
        const std::size_t n = pixels * static_cast<std::size_t>(bpp);
        std::vector<std::uint8_t> in(n), prev(n), got(n + 1, 0xAB);  // the one byte of slack
        for (auto& v : in) v = static_cast<std::uint8_t>(rng());
        for (auto& v : prev) v = static_cast<std::uint8_t>(rng());
        std::vector<std::uint8_t> in_slack = in, prev_slack = prev;
        in_slack.push_back(0x5C);
        prev_slack.push_back(0x3A);
        ASSERT_TRUE(png_unfilter_row(type, in_slack.data(), prev_slack.data(), got.data(), n, bpp));
        got.pop_back();
        EXPECT_EQ(got, unfilter_reference(type, in, prev, bpp)) << "filter " << type << ", bpp " << bpp << ", " << n << " bytes";
      }
  std::uint8_t b[4] = {};
  EXPECT_FALSE(png_unfilter_row(5, b, b, b, 4, 1));
}

TEST(ImageCodec, DirectPngPathGivesLibpngsPixels) {
  // Random and smooth (Paeth / Sub-friendly) images in grey, RGB and RGBA, every filter type alone
  // and libpng's adaptive mix, one IDAT or many: the direct path takes each file and gives libpng's
  // pixels in both modes.
  cv::RNG rng(17);
  int files = 0;
  for (const int cn : {1, 3, 4})
    for (const cv::Size size : {cv::Size(1, 1), cv::Size(2, 3), cv::Size(17, 5), cv::Size(64, 33)})
      for (const bool smooth : {false, true}) {
        cv::Mat m(size, CV_8UC(cn));
        rng.fill(m, cv::RNG::UNIFORM, 0, 256);
        if (smooth) cv::GaussianBlur(m, m, cv::Size(5, 5), 2.0);
        for (const int filters : {PNG_FILTER_NONE, PNG_FILTER_SUB, PNG_FILTER_UP, PNG_FILTER_AVG, PNG_FILTER_PAETH, PNG_ALL_FILTERS})
          for (const std::size_t idat : {std::size_t{8192}, std::size_t{16}}) {
            const std::vector<std::uint8_t> f = libpng_file(m, filters, idat);
            ASSERT_FALSE(f.empty());
            for (const ImageRead mode : {ImageRead::color, ImageRead::unchanged}) {
              cv::Mat direct, reference;
              ASSERT_TRUE(decode_png_direct(f.data(), f.size(), mode, direct)) << cn << " channels, " << size << ", filters " << filters;
              ASSERT_EQ(codec_detail::decode_png_libpng(f.data(), f.size(), mode, reference), codec_detail::Native::decoded);
              EXPECT_TRUE(same(direct, reference)) << cn << " channels, " << size << ", filters " << filters << ", IDAT " << idat
                                                   << ": direct " << describe(direct) << ", libpng " << describe(reference);
              ++files;
            }
          }
      }
  EXPECT_EQ(files, 3 * 4 * 2 * 6 * 2 * 2);
}

TEST(ImageCodec, DirectPngPathLeavesWhatItDoesNotOwnToLibpng) {
  // What libpng decides (a broken CRC, a short or long stream, a bad filter byte, interlacing,
  // 16-bit samples, a palette, transparency) never takes the direct path, and decode_native's
  // verdict is libpng's.
  cv::Mat m(9, 11, CV_8UC3);
  cv::RNG(3).fill(m, cv::RNG::UNIFORM, 0, 256);
  const std::vector<std::uint8_t> good = libpng_file(m, PNG_ALL_FILTERS, 8192);
  cv::Mat out;
  ASSERT_TRUE(decode_png_direct(good.data(), good.size(), ImageRead::color, out));
  auto idat_at = [&](const std::vector<std::uint8_t>& f) {
    for (std::size_t p = 8; p + 8 <= f.size();) {
      const std::size_t len = png_get_uint_32(f.data() + p);
      if (std::memcmp(f.data() + p + 4, "IDAT", 4) == 0) return p;
      p += len + 12;
    }
    return std::size_t{0};
  };
  const std::size_t idat = idat_at(good);
  ASSERT_GT(idat, 0u);
  auto expect_left = [&](const std::vector<std::uint8_t>& f, const char* what) {
    cv::Mat direct, native, reference;
    EXPECT_FALSE(decode_png_direct(f.data(), f.size(), ImageRead::color, direct)) << what;
    const codec_detail::Native a = codec_detail::decode_native(f.data(), f.size(), ImageRead::color, native);
    const codec_detail::Native b = codec_detail::decode_png_libpng(f.data(), f.size(), ImageRead::color, reference);
    EXPECT_EQ(a, b) << what;
    EXPECT_TRUE(same(native, reference)) << what;
  };
  std::vector<std::uint8_t> f = good;
  f[idat + 8 + 3] ^= 0x40;  // inside the stream: the CRC no longer matches
  expect_left(f, "IDAT CRC");
  f = good;
  f.erase(f.end() - 12, f.end());  // no IEND
  expect_left(f, "no IEND");
  // A stream one row short: the same rows of an image one row shorter, under this header.
  const std::vector<std::uint8_t> shorter = libpng_file(m.rowRange(0, 8), PNG_ALL_FILTERS, 8192);
  f = shorter;
  std::copy(good.begin() + 16, good.begin() + 33, f.begin() + 16);  // good's IHDR (9 rows) with its CRC
  expect_left(f, "short stream");
  const std::vector<std::uint8_t> longer = libpng_file(cv::Mat(10, 11, CV_8UC3, cv::Scalar(1, 2, 3)), PNG_ALL_FILTERS, 8192);
  f = longer;
  std::copy(good.begin() + 16, good.begin() + 33, f.begin() + 16);
  expect_left(f, "long stream");
  f = good;
  f[idat + 8 + 2] = 0;  // the first byte of the stream's first (stored or Huffman) block: undecodable
  expect_left(f, "damaged stream");
  expect_left(libpng_file(m, PNG_ALL_FILTERS, 8192, true), "Adam7");
  // libpng's chunk limits: any chunk over 8 MB, an IDAT over that and over what its rows need.
  auto with_chunk = [&](const char* type, std::size_t len, std::size_t at) {
    std::vector<std::uint8_t> c = {static_cast<std::uint8_t>(len >> 24), static_cast<std::uint8_t>(len >> 16),
                                   static_cast<std::uint8_t>(len >> 8), static_cast<std::uint8_t>(len)};
    c.insert(c.end(), type, type + 4);
    c.resize(8 + len, 0);
    const std::uint32_t crc = static_cast<std::uint32_t>(::crc32(0, c.data() + 4, static_cast<uInt>(len + 4)));
    for (int k = 3; k >= 0; --k) c.push_back(static_cast<std::uint8_t>(crc >> (8 * k)));
    std::vector<std::uint8_t> g = good;
    g.insert(g.begin() + static_cast<std::ptrdiff_t>(at), c.begin(), c.end());
    return g;
  };
  f = with_chunk("teSt", 4000, idat);
  ASSERT_TRUE(decode_png_direct(f.data(), f.size(), ImageRead::color, out)) << "a small private chunk is skipped";
  expect_left(with_chunk("teSt", 8000001, idat), "an 8 MB ancillary chunk");
  expect_left(with_chunk("IDAT", 8000001, good.size() - 12), "an 8 MB IDAT of nothing after the stream");
  // 16-bit, palette, 1-bit, grey + alpha, transparency and EXIF files, as Pillow writes them.
  for (const char* name : {"png_gray16.png", "png_palette8.png", "png_palette4.png", "png_gray1.png", "png_gray_alpha8.png",
                           "png_rgb8_trns.png", "png_gray8_trns.png", "png_rgb8_exif6.png"})
    expect_left(bytes_of(fixtures() + "/" + name), name);
}

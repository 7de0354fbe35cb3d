#include <gtest/gtest.h>

#include <png.h>

#include <cstdio>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "frontier_seg/error.hpp"
#include "metrics/ground_truth.hpp"
#include "test_util.hpp"

using namespace frontier_seg;
namespace fs = std::filesystem;

TEST(GroundTruth, ColormapParsingErrorsNameTheLine) {
  EXPECT_EQ(parse_colormap("# c\n0 void 0 0 0\n1 dirt 108 64 20\n", "m.txt").size(), 2u);
  try {
    parse_colormap("0 void 0 0\n", "m.txt");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("line 1"), std::string::npos);
  }
  EXPECT_THROW(parse_colormap("0 a 0 0 300\n", "m.txt"), Error);
  EXPECT_THROW(parse_colormap("1 a 0 0 0\n1 b 1 1 1\n", "m.txt"), Error);
  EXPECT_THROW(parse_colormap("", "m.txt"), Error);
}

TEST(GroundTruth, UnknownColourIsAnErrorNamingColourAndFile) {
  fst::TempDir t;
  std::ofstream(t / "cm.txt") << "0 void 0 0 0\n1 grass 0 255 0\n";
  cv::Mat img(4, 4, CV_8UC3, cv::Scalar(0, 255, 0));
  img.at<cv::Vec3b>(2, 3) = cv::Vec3b(1, 2, 3);  // BGR
  cv::imwrite(t / "gt.png", img);
  GroundTruth gt(GtFormat::Color, t / "cm.txt", 0, t / "gt.png");
  int w, h;
  try {
    gt.read(t / "gt.png", w, h);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.file(), t / "gt.png");
    EXPECT_NE(e.problem().find("3 2 1"), std::string::npos) << e.what();
  }
}

TEST(GroundTruth, CamVidRealFilesAndPairing) {
  FS_REQUIRE_SHARED("data/camvid/CamVid/val/0016E5_07959.png");
  const std::string gtp = find_ground_truth(GtFormat::CamVid, shared_path, "0016E5_07959", "");
  ASSERT_FALSE(gtp.empty());
  EXPECT_NE(gtp.find("valannot"), std::string::npos);
  GroundTruth gt(GtFormat::CamVid, "", -1, gtp);
  ASSERT_EQ(gt.class_names().size(), 11u);
  int w, h;
  std::vector<std::int32_t> g = gt.read(gtp, w, h);
  EXPECT_EQ(w, 480);
  EXPECT_EQ(h, 360);
  std::vector<std::size_t> count(11, 0);
  std::size_t voids = 0;
  for (auto c : g) c < 0 ? ++voids : ++count[static_cast<std::size_t>(c)];
  EXPECT_GT(count[3], g.size() / 10);  // road is a large part of a driving frame
  EXPECT_GT(count[0], g.size() / 20);  // and sky
  EXPECT_LT(voids, g.size() / 5);
}

TEST(GroundTruth, RugdSampleEveryColourKnown) {
  FS_REQUIRE_SHARED("data/rugd-sample/RUGD_sample-data/images");
  std::size_t files = 0;
  std::unique_ptr<GroundTruth> gt;
  std::vector<std::size_t> count;
  for (const auto& e : fs::directory_iterator(shared_path)) {
    const std::string gtp = find_ground_truth(GtFormat::Rugd, e.path().string(), "", "");
    ASSERT_FALSE(gtp.empty()) << e.path();
    if (!gt) {
      gt = std::make_unique<GroundTruth>(GtFormat::Rugd, "", -1, gtp);
      count.assign(gt->class_names().size(), 0);
    }
    int w, h;
    std::vector<std::int32_t> g = gt->read(gtp, w, h);  // throws on any unknown colour
    EXPECT_EQ(w, 688);
    EXPECT_EQ(h, 550);
    for (auto c : g)
      if (c >= 0) ++count[static_cast<std::size_t>(c)];
    ++files;
  }
  EXPECT_EQ(files, 26u);
  EXPECT_EQ(gt->class_names().size(), 24u);  // 25 entries, void excluded
  std::size_t present = 0;
  for (auto c : count) present += c > 0;
  EXPECT_GE(present, 8u);
}

TEST(GroundTruth, RellisIdsWithOntology) {
  FS_REQUIRE_SHARED("data/rellis3d-example/data/Rellis_3D_image_example/pylon_camera_node");
  std::size_t files = 0;
  for (const auto& e : fs::directory_iterator(shared_path)) {
    const std::string gtp = find_ground_truth(GtFormat::Rellis, e.path().string(), "", "");
    ASSERT_FALSE(gtp.empty()) << e.path();
    GroundTruth gt(GtFormat::Rellis, "", -1, gtp);
    EXPECT_EQ(gt.class_names().size(), 19u);
    int w, h;
    std::vector<std::int32_t> g = gt.read(gtp, w, h);
    EXPECT_EQ(w, 1920);
    EXPECT_EQ(h, 1200);
    std::size_t valid = 0;
    for (auto c : g) valid += c >= 0;
    EXPECT_GT(valid, g.size() / 2);
    ++files;
  }
  EXPECT_EQ(files, 4u);
}

TEST(GroundTruth, GtDirMatchesByStem) {
  fst::TempDir t;
  fs::create_directories(t / "gt/sub");
  cv::imwrite(t / "gt/sub/frame_7.png", cv::Mat(2, 2, CV_8U, cv::Scalar(1)));
  EXPECT_EQ(find_ground_truth(GtFormat::Ids, "/any/where/frame_7.jpg", "frame_7", t / "gt"), t / "gt/sub/frame_7.png");
  EXPECT_EQ(find_ground_truth(GtFormat::Ids, "/v.mp4#7", "frame_7", t / "gt"), t / "gt/sub/frame_7.png");
  EXPECT_EQ(find_ground_truth(GtFormat::Ids, "/any/x.jpg", "x", t / "gt"), "");
  // Label folders linked in from elsewhere are searched too (once, a loop in the links included).
  fs::create_directories(t / "store");
  cv::imwrite(t / "store/frame_9.png", cv::Mat(2, 2, CV_8U, cv::Scalar(1)));
  fs::create_directories(t / "gt2");
  fs::create_directory_symlink(t / "store", t / "gt2/seq");
  fs::create_directory_symlink(t / "gt2", t / "store/loop");
  EXPECT_EQ(find_ground_truth(GtFormat::Ids, "/any/frame_9.jpg", "frame_9", t / "gt2"), t / "gt2/seq/frame_9.png");
}

namespace {
// A 4-bit palette-indexed PNG written by libpng itself (as YCOR's are): indices, not colours, are ids.
void write_palette_png4(const std::string& path, int w, int h, const std::vector<std::uint8_t>& idx) {
  FILE* f = std::fopen(path.c_str(), "wb");
  ASSERT_NE(f, nullptr);
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png_create_info_struct(png);
  png_init_io(png, f);
  png_set_IHDR(png, info, static_cast<png_uint_32>(w), static_cast<png_uint_32>(h), 4, PNG_COLOR_TYPE_PALETTE,
               PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  // Palette colours deliberately unlike the ontology's (white for 0): a colour-based reader would fail.
  png_color pal[16];
  for (int i = 0; i < 16; ++i) pal[i] = {static_cast<png_byte>(255 - i), static_cast<png_byte>(i * 9), 7};
  png_set_PLTE(png, info, pal, 16);
  png_write_info(png, info);
  png_set_packing(png);
  for (int y = 0; y < h; ++y) png_write_row(png, const_cast<png_bytep>(idx.data() + static_cast<std::size_t>(y) * w));
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  std::fclose(f);
}
}  // namespace

TEST(GroundTruth, YcorPaletteIndicesAreClassIds) {
  fst::TempDir t;
  fs::create_directories(t / "ycor/yamaha_v0/train/iid000007");
  std::ofstream(t / "ycor/classes.txt") << "0 void 0 0 0\n1 smooth_trail 210 180 140\n2 grass 124 252 0\n"
                                           "7 high_vegetation 0 100 0\n8 sky 135 206 235\n";
  const std::string frame = t / "ycor/yamaha_v0/train/iid000007/rgb.jpg";
  cv::imwrite(frame, cv::Mat(6, 5, CV_8UC3, cv::Scalar(1, 2, 3)));
  std::vector<std::uint8_t> idx(5 * 6);
  for (std::size_t i = 0; i < idx.size(); ++i) idx[i] = std::vector<std::uint8_t>{0, 1, 2, 7, 8}[i % 5];
  const std::string lab = t / "ycor/yamaha_v0/train/iid000007/labels.png";
  write_palette_png4(lab, 5, 6, idx);
  EXPECT_EQ(detect_gt_format(frame), GtFormat::Ycor);
  EXPECT_EQ(find_ground_truth(GtFormat::Ycor, frame, "iid000007_rgb", ""), lab);
  EXPECT_EQ(find_ground_truth(GtFormat::Auto, frame, "iid000007_rgb", ""), lab);
  GroundTruth gt(GtFormat::Ycor, "", -1, lab);  // classes.txt found above the frame folders
  ASSERT_EQ(gt.class_names().size(), 4u);
  EXPECT_EQ(gt.class_names()[3], "sky");
  int w = 0, h = 0;
  const std::vector<std::int32_t> g = gt.read(lab, w, h);
  EXPECT_EQ(w, 5);
  EXPECT_EQ(h, 6);
  for (std::size_t i = 0; i < g.size(); ++i) EXPECT_EQ(g[i], (std::vector<std::int32_t>{-1, 0, 1, 2, 3}[i % 5])) << i;
  auto expect_refused = [&](const std::string& needle) {
    try {
      gt.read(lab, w, h);
      FAIL() << "accepted; expected an error mentioning '" << needle << "'";
    } catch (const Error& e) {
      EXPECT_EQ(e.file(), lab);
      EXPECT_NE(e.problem().find(needle), std::string::npos) << e.what();
    }
  };
  // An index the ontology lacks names the file, the id and the pixel.
  idx[13] = 5;
  write_palette_png4(lab, 5, 6, idx);
  expect_refused("unknown class id 5 at x=3 y=2");
  // A colour image is refused, not read as ids; a truncated one is called damaged.
  cv::imwrite(lab, cv::Mat(6, 5, CV_8UC3, cv::Scalar(0, 100, 0)));
  expect_refused("expected palette indices or 8-bit grey ids, got a colour image");
  std::ofstream(lab, std::ios::trunc) << "\x89PNG\r\n\x1a\n truncated";
  expect_refused("damaged PNG");
}

TEST(GroundTruth, YcorRealFile) {
  FS_REQUIRE_SHARED("data/ycor-train/yamaha_v0/train/iid000000/rgb.jpg");
  EXPECT_EQ(detect_gt_format(shared_path), GtFormat::Ycor);
  const std::string lab = find_ground_truth(GtFormat::Auto, shared_path, "", "");
  GroundTruth gt(GtFormat::Ycor, "", -1, lab);
  EXPECT_EQ(fs::path(gt.ontology()).filename(), "classes.txt");  // the file beside the data wins
  ASSERT_EQ(gt.class_names().size(), 8u);
  EXPECT_EQ(gt.class_names()[0], "smooth_trail");
  int w = 0, h = 0;
  const std::vector<std::int32_t> g = gt.read(lab, w, h);
  ASSERT_EQ(w, 1024);
  ASSERT_EQ(h, 544);
  // Counts of this frame's palette indices (decoded independently with Python's zlib): 0 void
  // 5725, 1 smooth_trail 218051, 2 traversable_grass 74999, 7 high_vegetation 258281.
  std::vector<std::size_t> count(8, 0);
  std::size_t voids = 0;
  for (auto c : g) c < 0 ? ++voids : ++count[static_cast<std::size_t>(c)];
  EXPECT_EQ(voids, 5725u);
  EXPECT_EQ(count[0], 218051u);
  EXPECT_EQ(count[1], 74999u);
  EXPECT_EQ(count[6], 258281u);
  EXPECT_EQ(count[2] + count[3] + count[4] + count[5] + count[7], 0u);
}

// A copy of a dataset without its ontology file (classes.txt, RUGD_annotation-colormap.txt) takes
// the release's ontology: the same classes, in the same order, as the shared data's own file
// gives, and the same class of every pixel of a real annotation.
TEST(GroundTruth, ReleaseOntologiesStandInForAMissingOntologyFile) {
  FS_REQUIRE_SHARED("data");
  struct Case {
    GtFormat format;
    std::string frame, annotation, ontology;  // relative to data/; the copy keeps the frame's layout
  };
  const std::string rellis = "rellis3d-example/data/Rellis_3D_image_example/";
  std::string rellis_frame;
  for (const auto& e : fs::directory_iterator(shared_path + "/" + rellis + "pylon_camera_node"))
    if (rellis_frame.empty() || e.path().filename().string() < rellis_frame) rellis_frame = e.path().filename().string();
  const std::string rellis_stem = fs::path(rellis_frame).stem().string();
  const std::vector<Case> cases = {
      {GtFormat::Ycor, "ycor-train/yamaha_v0/train/iid000000/rgb.jpg", "ycor-train/yamaha_v0/train/iid000000/labels.png",
       "ycor-train/classes.txt"},
      {GtFormat::Rugd, "rugd-sample/RUGD_sample-data/images/creek_00001.png", "rugd-sample/RUGD_sample-data/annotations/creek_00001.png",
       "rugd-sample/RUGD_annotation-colormap.txt"},
      {GtFormat::Rellis, rellis + "pylon_camera_node/" + rellis_frame, rellis + "pylon_camera_node_label_id/" + rellis_stem + ".png",
       "rellis3d-example/classes.txt"}};
  for (const Case& c : cases) {
    SCOPED_TRACE(format_name(c.format));
    if (!fs::exists(shared_path + "/" + c.frame)) GTEST_SKIP() << "skipped: " << c.frame << " not in the shared data";
    fst::TempDir t;
    for (const std::string& rel : {c.frame, c.annotation}) {
      fs::create_directories(fs::path(t / rel).parent_path());
      fs::copy_file(shared_path + "/" + rel, t / rel);
    }
    ASSERT_EQ(detect_gt_format(t / c.frame), c.format);
    const std::string lab = find_ground_truth(c.format, t / c.frame, "", "");
    ASSERT_EQ(lab, t / c.annotation);
    const GroundTruth with(c.format, shared_path + "/" + c.ontology, -1, lab);
    const GroundTruth without(c.format, "", -1, lab);
    EXPECT_EQ(without.ontology().rfind("built-in ", 0), 0u) << without.ontology();
    EXPECT_EQ(without.class_names(), with.class_names());
    int w1 = 0, h1 = 0, w2 = 0, h2 = 0;
    const std::vector<std::int32_t> a = with.read(lab, w1, h1), b = without.read(lab, w2, h2);
    EXPECT_EQ(a, b);
    std::size_t classed = 0;
    for (auto v : b) classed += v >= 0;
    EXPECT_GT(classed, b.size() / 2);
  }
}

// Without classes.txt, only labels in YCOR's own palette are taken for YCOR's classes.
TEST(GroundTruth, YcorWithoutOntologyNeedsTheReleasePalette) {
  fst::TempDir t;
  fs::create_directories(t / "y/iid000001");
  cv::imwrite(t / "y/iid000001/rgb.jpg", cv::Mat(6, 5, CV_8UC3, cv::Scalar(1, 2, 3)));
  const std::string lab = t / "y/iid000001/labels.png";
  write_palette_png4(lab, 5, 6, std::vector<std::uint8_t>(30, 1));  // a palette of its own
  try {
    GroundTruth gt(GtFormat::Ycor, "", -1, lab);
    FAIL() << "accepted labels whose palette is not YCOR's";
  } catch (const Error& e) {
    EXPECT_EQ(e.file(), lab);
    EXPECT_NE(e.problem().find("palette is not the YCOR release's; pass it with --colormap"), std::string::npos) << e.what();
  }
}

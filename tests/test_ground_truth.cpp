#include <gtest/gtest.h>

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
}

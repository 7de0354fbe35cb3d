#include <gtest/gtest.h>

#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "frontier_seg/error.hpp"
#include "io/frame_source.hpp"
#include "test_util.hpp"

using namespace frontier_seg;
namespace fs = std::filesystem;

namespace {
void write_png(const std::string& path, int w, int h, int value) {
  fs::create_directories(fs::path(path).parent_path());
  cv::imwrite(path, cv::Mat(h, w, CV_8UC3, cv::Scalar(value, value, value)));
}
std::vector<FrameRef> drain(FrameSource& s) {
  std::vector<FrameRef> out;
  cv::Mat m;
  FrameRef r;
  while (s.next(m, r)) out.push_back(r);
  return out;
}
}  // namespace

TEST(FrameSource, NaturalOrder) {
  EXPECT_TRUE(natural_less("f2.png", "f10.png"));
  EXPECT_FALSE(natural_less("f10.png", "f2.png"));
  EXPECT_TRUE(natural_less("a_9_b", "a_10_a"));
  EXPECT_TRUE(natural_less("frame", "frame1"));
  EXPECT_FALSE(natural_less("x", "x"));
}

TEST(FrameSource, FolderInNaturalOrderSkippingNonImages) {
  fst::TempDir t;
  for (int i : {10, 2, 1}) write_png(t / ("in/f" + std::to_string(i) + ".png"), 8, 8, i);
  std::ofstream(t / "in/notes.txt") << "x";
  auto src = FrameSource::open(t / "in");
  auto refs = drain(*src);
  ASSERT_EQ(refs.size(), 3u);
  EXPECT_EQ(refs[0].name, "f1");
  EXPECT_EQ(refs[1].name, "f2");
  EXPECT_EQ(refs[2].name, "f10");
  EXPECT_EQ(src->size_hint(), 3u);
  // Random access (a rank taking frames from the far end of a neighbour's run): seek, then next.
  cv::Mat img;
  FrameRef r;
  ASSERT_TRUE(src->seek(1));
  ASSERT_TRUE(src->next(img, r));
  EXPECT_EQ(r.name, "f2");
  EXPECT_EQ(img.at<cv::Vec3b>(0, 0)[0], 2);
  ASSERT_TRUE(src->seek(0));
  ASSERT_TRUE(src->next(img, r));
  EXPECT_EQ(r.name, "f1");
  EXPECT_TRUE(src->seek(3));  // the end: next() says so
  EXPECT_FALSE(src->next(img, r));
  EXPECT_FALSE(src->seek(4));
}

TEST(FrameSource, FolderOfFrameFoldersTakesTheRgbImages) {
  // YCOR's layout: iidNNNNNN/{rgb.jpg,labels.png}; every stem is "rgb".
  fst::TempDir t;
  for (int i : {12, 3, 0}) {
    char d[32];
    std::snprintf(d, sizeof d, "in/iid%06d/", i);
    write_png(t / (std::string(d) + "rgb.png"), 8, 8, i);
    write_png(t / (std::string(d) + "labels.png"), 8, 8, 200);
  }
  write_png(t / "in/more/f10.png", 8, 8, 10);  // a sub-folder without rgb.*: all its images
  write_png(t / "in/more/f9.png", 8, 8, 9);
  auto src = FrameSource::open(t / "in");
  const auto refs = drain(*src);
  ASSERT_EQ(refs.size(), 5u);
  EXPECT_EQ(refs[0].name, "iid000000_rgb");
  EXPECT_EQ(refs[1].name, "iid000003_rgb");
  EXPECT_EQ(refs[2].name, "iid000012_rgb");
  EXPECT_EQ(refs[3].name, "f9");
  EXPECT_EQ(refs[4].name, "f10");
  for (const auto& r : refs) EXPECT_EQ(r.input.find("labels"), std::string::npos) << r.input;
}

TEST(FrameSource, DatasetRootLeavesOutItsLabelFolders) {
  // CamVid's val/ + valannot/, RUGD's images/ + annotations/, RELLIS-3D's camera folder and its
  // _label_id / _label_color twins, all under one root.
  fst::TempDir t;
  write_png(t / "in/val/a_1.png", 8, 8, 1);
  write_png(t / "in/valannot/a_1.png", 8, 8, 200);
  write_png(t / "in/rugd/images/b_1.png", 8, 8, 2);
  write_png(t / "in/rugd/annotations/b_1.png", 8, 8, 200);
  write_png(t / "in/RUGD_annotations/s/c_1.png", 8, 8, 200);
  write_png(t / "in/seq/pylon_camera_node/d_1.png", 8, 8, 3);
  write_png(t / "in/seq/pylon_camera_node_label_id/d_1.png", 8, 8, 200);
  write_png(t / "in/seq/pylon_camera_node_label_color/d_1.png", 8, 8, 200);
  const auto refs = drain(*FrameSource::open(t / "in"));
  ASSERT_EQ(refs.size(), 3u);
  EXPECT_EQ(fs::path(refs[0].input).parent_path().filename(), "images");
  EXPECT_EQ(fs::path(refs[1].input).parent_path().filename(), "pylon_camera_node");
  EXPECT_EQ(fs::path(refs[2].input).parent_path().filename(), "val");
  // Only label folders: the error says why nothing was taken.
  write_png(t / "only/valannot/a_1.png", 8, 8, 200);
  try {
    FrameSource::open(t / "only");
    FAIL() << "no frames, no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("1 in label folders"), std::string::npos) << e.what();
  }
}

TEST(FrameSource, FolderOfLinkedFrameFoldersFollowsTheLinksOnce) {
  // A dataset assembled from links into a shared store, with a link back up the tree.
  fst::TempDir t;
  for (int i : {3, 0}) {
    char d[32];
    std::snprintf(d, sizeof d, "store/iid%06d/", i);
    write_png(t / (std::string(d) + "rgb.png"), 8, 8, i);
    write_png(t / (std::string(d) + "labels.png"), 8, 8, 200);
  }
  fs::create_directories(t / "in");
  fs::create_directory_symlink(t / "store/iid000000", t / "in/iid000000");
  fs::create_directory_symlink(t / "store/iid000003", t / "in/iid000003");
  fs::create_directory_symlink(t / "in", t / "in/iid000003/again");  // a loop
  auto src = FrameSource::open(t / "in");
  const auto refs = drain(*src);
  ASSERT_EQ(refs.size(), 2u);
  EXPECT_EQ(refs[0].name, "iid000000_rgb");
  EXPECT_EQ(refs[1].name, "iid000003_rgb");
  cv::Mat img;
  FrameRef r;
  ASSERT_TRUE(src->seek(1));
  ASSERT_TRUE(src->next(img, r));
  EXPECT_EQ(img.at<cv::Vec3b>(0, 0)[0], 3);
}

TEST(FrameSource, ListFileRelativePathsStrideAndCollidingStems) {
  fst::TempDir t;
  write_png(t / "data/a/rgb.jpg", 8, 8, 1);
  write_png(t / "data/b/rgb.jpg", 12, 6, 2);
  write_png(t / "data/c/rgb.jpg", 8, 8, 3);
  std::ofstream(t / "data/list.txt") << "# frames\na/rgb.jpg\n\nb/rgb.jpg\r\n" << (t / "data/c/rgb.jpg") << "\n";
  auto refs = drain(*FrameSource::open(t / "data/list.txt"));
  ASSERT_EQ(refs.size(), 3u);
  EXPECT_EQ(refs[0].name, "a_rgb");
  EXPECT_EQ(refs[1].name, "b_rgb");
  EXPECT_EQ(refs[2].name, "c_rgb");
  auto strided = drain(*FrameSource::open(t / "data/list.txt", 2));
  ASSERT_EQ(strided.size(), 2u);
  EXPECT_EQ(strided[1].name, "c_rgb");  // names are derived from the frames kept
}

TEST(FrameSource, UniqueNamesHandleSameStemDifferentExtension) {
  auto n = unique_names({"/x/a.png", "/x/a.jpg", "/x/b.png"});
  EXPECT_EQ(n.size(), 3u);
  EXPECT_NE(n[0], n[1]);
  EXPECT_EQ(n[2], "b");
}

TEST(FrameSource, CorruptFrameIsNamedAndSkippable) {
  fst::TempDir t;
  write_png(t / "in/1.png", 8, 8, 1);
  std::ofstream(t / "in/2.png") << "not a png";
  write_png(t / "in/3.png", 8, 8, 3);
  auto src = FrameSource::open(t / "in");
  cv::Mat m;
  FrameRef r;
  ASSERT_TRUE(src->next(m, r));
  try {
    src->next(m, r);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Input);
    EXPECT_NE(e.file().find("2.png"), std::string::npos);
  }
  ASSERT_TRUE(src->next(m, r));
  EXPECT_EQ(r.name, "3");
}

TEST(FrameSource, BadInputsThrowNamingThePath) {
  fst::TempDir t;
  fs::create_directories(t / "empty");
  for (const std::string& p : {t / "missing", t / "empty"}) {
    try {
      FrameSource::open(p);
      FAIL() << p;
    } catch (const Error& e) {
      EXPECT_EQ(e.file(), p);
    }
  }
  std::ofstream(t / "junk.mp4") << "not a video";
  EXPECT_THROW(FrameSource::open(t / "junk.mp4"), Error);
  std::ofstream(t / "empty.txt") << "\n# nothing\n";
  EXPECT_THROW(FrameSource::open(t / "empty.txt"), Error);
}

TEST(FrameSource, VideoFileWithStride) {
  fst::TempDir t;
  const std::string path = t / "clip.avi";
  cv::VideoWriter vw(path, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 10, cv::Size(64, 48));
  ASSERT_TRUE(vw.isOpened());
  for (int i = 0; i < 9; ++i) vw.write(cv::Mat(48, 64, CV_8UC3, cv::Scalar(i * 20, 0, 0)));
  vw.release();
  auto src = FrameSource::open(path, 3);
  auto refs = drain(*src);
  ASSERT_EQ(refs.size(), 3u);
  EXPECT_EQ(refs[1].input, path + "#3");
  EXPECT_EQ(refs[2].name, "clip_000006");
  ASSERT_TRUE(src->seek(1));  // frame-exact (tests/test_video_source.cpp)
  cv::Mat bgr;
  FrameRef ref;
  ASSERT_TRUE(src->next(bgr, ref));
  EXPECT_EQ(ref.input, path + "#3");
}

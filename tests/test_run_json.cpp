// run.json written from a spill of frame entries (the online mode's bounded bookkeeping) and the
// atomic writer it goes through.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "frontier_seg/error.hpp"
#include "io/atomic_file.hpp"
#include "io/run_json.hpp"
#include "test_util.hpp"

namespace fs = std::filesystem;
using namespace frontier_seg;

namespace {
nlohmann::json a_run() {
  nlohmann::json run;
  run["tool"] = "frontier-seg";
  run["params"] = {{"window", 10}, {"k_global", 50}};
  run["skipped"] = nlohmann::json::array();
  run["timings_s"] = {{"total", 1.5}};
  return run;
}
std::vector<std::string> leftovers(const fs::path& dir) {
  std::vector<std::string> v;
  for (const auto& e : fs::directory_iterator(dir)) v.push_back(e.path().filename().string());
  return v;
}
}  // namespace

// The streamed file is byte for byte what run.dump(2) gives with the frames in memory, for no,
// one and several frames (nested values and strings that need escaping included).
TEST(RunJson, StreamedFramesGiveTheDumpOfTheWholeRun) {
  fst::TempDir t;
  for (int n : {0, 1, 3}) {
    nlohmann::json frames = nlohmann::json::array();
    std::ofstream spill(t / "frames.jsonl");
    for (int i = 0; i < n; ++i) {
      nlohmann::json f = {{"index", i}, {"input", "dir with \"quotes\"\n/" + std::to_string(i) + ".png"},
                          {"labels", "labels/" + std::to_string(i) + ".png"}, {"stamp_ns", 100000000LL * i}};
      if (i == 2) f["extra"] = {{"nested", {1, 2, {{"k", "v"}}}}};
      frames.push_back(f);
      spill << f.dump() << "\n";
    }
    spill.close();
    const std::string out = t / "run.json";
    write_run_json_streaming(out, a_run(), t / "frames.jsonl");
    nlohmann::json whole = a_run();
    whole["frames"] = frames;
    EXPECT_EQ(read_file(out), whole.dump(2) + "\n") << n << " frames";
    if (n > 0) {  // eval reads it
      EXPECT_EQ(read_run_frames(t.path()).size(), static_cast<std::size_t>(n));
    }
  }
}

TEST(RunJson, BadSpillLineNamesTheFileAndLeavesTheOldRunJson) {
  fst::TempDir t;
  const std::string out = t / "run.json", spill = t / "frames.jsonl";
  write_text_atomic(out, "old\n");
  std::ofstream(spill) << "{\"index\": 0}\n{\"index\": \n";
  try {
    write_run_json_streaming(out, a_run(), spill);
    FAIL() << "no error for a truncated line";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Input);
    EXPECT_NE(std::string(e.what()).find("frames.jsonl"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("line 2"), std::string::npos) << e.what();
  }
  EXPECT_EQ(read_file(out), "old\n");
  EXPECT_EQ(leftovers(t.path()).size(), 2u);  // run.json and the spill: no temporary left
}

TEST(AtomicFileWriter, NothingUnderTheNameUntilCommitAndNothingLeftWithout) {
  fst::TempDir t;
  const std::string path = t / "out.txt";
  {
    AtomicFileWriter w(path);
    w.write("partial");
    EXPECT_FALSE(fs::exists(path));
  }
  EXPECT_TRUE(leftovers(t.path()).empty());
  AtomicFileWriter w(path);
  w.write("a");
  w.write(std::string("bc"));
  w.commit();
  EXPECT_EQ(read_file(path), "abc");
  EXPECT_THROW(w.write("more"), Error);
  EXPECT_EQ(leftovers(t.path()), std::vector<std::string>{"out.txt"});
  EXPECT_THROW(AtomicFileWriter(t / (std::string("no such dir") + "/" + "x")), Error);
}

// What a new run removes of an earlier one is read from the earlier run.json as it streams: only
// label PNGs and overlays inside the folder, never a path that climbs out or points elsewhere,
// and nothing at all from a file that is not our run.json.
TEST(RunJson, PreviousRunListsOnlyItsOwnOutputs) {
  nlohmann::json run = a_run();
  run["frames"] = nlohmann::json::array(
      {{{"index", 0}, {"input", "a.png"}, {"labels", "labels/a.png"}, {"overlay", "overlay/a.jpg"}},
       {{"index", 1}, {"input", "b.png"}, {"labels", "labels/./b.png"}, {"extra", {{"labels", "labels/nested.png"}}}},
       {{"index", 2}, {"labels", "../victim.png"}},
       {{"index", 3}, {"labels", "/etc/victim.png"}},
       {{"index", 4}, {"labels", "labels/../../victim.png"}},
       {{"index", 5}, {"labels", "labels/x.txt"}, {"overlay", "labels/y.jpg"}},
       {{"index", 6}, {"labels", "other/z.png"}, {"overlay", 7}},
       {{"index", 7}, {"labels", "labels/a..b.png"}}});
  run["labels"] = "labels/top-level.png";  // not in the frame list
  std::istringstream in(run.dump(2));
  const PreviousRun p = previous_run_files(in);
  EXPECT_TRUE(p.ours);
  EXPECT_EQ(p.files, (std::vector<std::string>{"labels/a.png", "overlay/a.jpg", "labels/b.png", "labels/a..b.png"}));
  for (const std::string& text : {std::string("{\"tool\": \"other\", \"frames\": [{\"labels\": \"labels/a.png\"}]}"),
                                  std::string("{\"frames\": [{\"labels\": \"labels/a.png\"}]}"),
                                  std::string("{\"tool\": \"frontier-seg\", \"frames\": [{\"labels\": \"labels/a.png\"}"),  // truncated
                                  std::string("[\"tool\", \"frontier-seg\"]"), std::string(""), std::string("\xff\xfe")}) {
    std::istringstream t(text);
    const PreviousRun q = previous_run_files(t);
    EXPECT_FALSE(q.ours) << text;
    EXPECT_TRUE(q.files.empty()) << text;
  }
}

TEST(RunJson, RemovePreviousRunTakesItsFilesAndLeavesTheRest) {
  fst::TempDir t;
  const fs::path out = t / "out";
  for (const char* d : {"labels", "overlay", "report"}) fs::create_directories(out / d);
  auto touch = [](const fs::path& p) { std::ofstream(p) << "x"; };
  for (const char* f : {"labels/a.png", "labels/b.png", "labels/mine.png", "overlay/a.jpg", "metrics.json", "confusion.csv",
                        "confusion.png", "report.html", "report/0_image.jpg", "report/0_gt.jpg", "report/3_pred.jpg",
                        "report/3_overlay.jpg", "notes.txt"})
    touch(out / f);
  touch(t / "victim.png");
  fs::create_directories(out / "labels/dir.png");  // listed, but a folder: never ours, left alone
  touch(out / "labels/dir.png/inside");
  nlohmann::json run = a_run();
  run["frames"] = nlohmann::json::array({{{"index", 0}, {"input", "a"}, {"labels", "labels/a.png"}, {"overlay", "overlay/a.jpg"}},
                                         {{"index", 1}, {"input", "b"}, {"labels", "labels/b.png"}},
                                         {{"index", 2}, {"input", "c"}, {"labels", "labels/gone.png"}},
                                         {{"index", 3}, {"input", "d"}, {"labels", "../victim.png"}},
                                         {{"index", 4}, {"input", "e"}, {"labels", "labels/dir.png"}}});
  write_text_atomic((out / "run.json").string(), run.dump(2));
  EXPECT_EQ(remove_previous_run(out.string()), 12u);  // 3 frame files (gone.png was), 4 of eval, 4 report images, run.json
  std::vector<std::string> left;
  for (const auto& e : fs::recursive_directory_iterator(out)) left.push_back(fs::relative(e.path(), out).generic_string());
  std::sort(left.begin(), left.end());
  EXPECT_EQ(left, (std::vector<std::string>{"labels", "labels/dir.png", "labels/dir.png/inside", "labels/mine.png", "notes.txt", "overlay"}));
  EXPECT_TRUE(fs::exists(t / "victim.png"));
  // Nothing of ours there (no run.json, or another tool's): nothing removed.
  EXPECT_EQ(remove_previous_run(out.string()), 0u);
  write_text_atomic((out / "run.json").string(), "{\"tool\": \"other\", \"frames\": [{\"labels\": \"labels/mine.png\"}]}");
  EXPECT_EQ(remove_previous_run(out.string()), 0u);
  EXPECT_TRUE(fs::exists(out / "labels/mine.png"));
  EXPECT_TRUE(fs::exists(out / "run.json"));
}

// Frame inputs recorded relative to the folder segment ran in are found from any other folder
// (eval and report read them); absolute ones, missing files and a video frame's "#N" are kept.
TEST(RunJson, RelativeFrameInputsResolveAgainstTheRunsFolder) {
  fst::TempDir t;
  fs::create_directories(t / "data/seq");
  std::ofstream(t / "data/seq/a.png") << "x";
  std::ofstream(t / "data/v.mp4") << "x";
  nlohmann::json run = a_run();
  run["cwd"] = std::string(t / "data");
  run["frames"] = {{{"index", 0}, {"input", "seq/a.png"}, {"labels", "labels/a.png"}},
                   {{"index", 1}, {"input", "v.mp4#7"}, {"labels", "labels/v_7.png"}},
                   {{"index", 2}, {"input", "seq/gone.png"}, {"labels", "labels/gone.png"}},
                   {{"index", 3}, {"input", "/abs/b.png"}, {"labels", "labels/b.png"}},
                   {{"index", 4}, {"input", "v.mp4#/cam/image#3"}, {"labels", "labels/m_3.png"}}};
  const auto f = parse_run_frames(run.dump(), t / "out", t / "out/run.json");
  ASSERT_EQ(f.size(), 5u);
  EXPECT_EQ(f[4].input, std::string(t / "data/v.mp4") + "#/cam/image#3");  // a bag message
  EXPECT_EQ(f[0].input, std::string(t / "data/seq/a.png"));
  EXPECT_EQ(f[1].input, std::string(t / "data/v.mp4") + "#7");
  EXPECT_EQ(f[2].input, "seq/gone.png");
  EXPECT_EQ(f[3].input, "/abs/b.png");
  run.erase("cwd");  // a run.json from before the folder was recorded: inputs as written
  EXPECT_EQ(parse_run_frames(run.dump(), t / "out", t / "out/run.json")[0].input, "seq/a.png");
}

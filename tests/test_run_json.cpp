// run.json written from a spill of frame entries (the online mode's bounded bookkeeping) and the
// atomic writer it goes through.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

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

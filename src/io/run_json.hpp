#pragma once
// run.json: the record of a segment run (parameters, timings, frames) that eval and report read.
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "frontier_seg/params.hpp"

namespace frontier_seg {

nlohmann::json params_to_json(const PipelineParams& p);

struct RunFrame {
  std::size_t index = 0;
  std::string input;   ///< path as read (video frames: "video#N")
  std::string labels;  ///< absolute path of the label PNG
};

/// Writes `run` to `path` atomically as run.dump(2) would with run["frames"] the array of the JSON
/// values in `frames_jsonl` (one per line), reading them one at a time: a stream's run.json never
/// holds its frames in memory. Throws Error(Input) for a bad line, Error(Output) on write failure.
void write_run_json_streaming(const std::string& path, nlohmann::json run, const std::string& frames_jsonl);

/// Reads OUTDIR/run.json's frame list; throws Error(Input) naming the file when it is missing or
/// malformed.
std::vector<RunFrame> read_run_frames(const std::string& outdir);
/// Parses run.json text (exposed for fuzzing).
std::vector<RunFrame> parse_run_frames(const std::string& text, const std::string& outdir, const std::string& path);

}  // namespace frontier_seg

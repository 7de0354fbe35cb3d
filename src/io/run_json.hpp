#pragma once
// run.json: the record of a segment run (parameters, timings, frames) that eval and report read.
#include <istream>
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

/// The files an earlier run left in its output folder, from its run.json text: the label PNGs and
/// overlays its frame list names, as normal paths relative to the folder — only those under labels/
/// (.png) and overlay/ (.jpg) without "..", so no entry can reach a file outside them. `ours`:
/// the text is a run.json of this tool (a JSON object with "tool": "frontier-seg"); when it is
/// not, nothing is listed. Parsed as a stream of events: memory holds the listed paths, not the
/// document (a stream's run.json may list 10^6 frames). Never throws on bad text (exposed for fuzzing).
struct PreviousRun {
  bool ours = false;
  std::vector<std::string> files;
};
PreviousRun previous_run_files(std::istream& run_json);

/// Before a run writes into `outdir`: removes what an earlier run of this tool left there — the
/// label PNGs and overlays its run.json lists, the evaluation that described it (metrics.json,
/// confusion.csv / .png, report.html and the report/ images) and, last, run.json itself — so that
/// the folder never mixes two runs' frames and no metrics outlive the labels they scored. A folder
/// without our run.json is left alone (a user's own files are never removed). Returns the number
/// of files removed; throws Error(Output) naming the file that cannot be removed.
std::size_t remove_previous_run(const std::string& outdir);

}  // namespace frontier_seg

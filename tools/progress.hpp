#pragma once
// The CLI's progress bar on stderr: frames, fps and ETA. Redrawn in place on a terminal; on a pipe
// or file, a plain line every few seconds.
#include <chrono>
#include <cstddef>
#include <string>

class ProgressBar {
 public:
  explicit ProgressBar(bool enabled);
  void update(const std::string& stage, std::size_t done, std::size_t total);
  /// Ends the current line (before other messages and at the end).
  void finish_line();

 private:
  bool enabled_, tty_;
  bool open_ = false;
  std::string stage_;
  std::chrono::steady_clock::time_point start_, last_;
};

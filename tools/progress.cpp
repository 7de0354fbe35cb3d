#include "progress.hpp"

#include <unistd.h>

#include <cstdio>

ProgressBar::ProgressBar(bool enabled) : enabled_(enabled), tty_(::isatty(2) != 0) {
  start_ = last_ = std::chrono::steady_clock::now();
}

void ProgressBar::update(const std::string& stage, std::size_t done, std::size_t total) {
  if (!enabled_) return;
  const auto now = std::chrono::steady_clock::now();
  if (stage != stage_) {
    finish_line();
    stage_ = stage;
    start_ = now;
  }
  const bool last = total > 0 && done >= total;
  const double since_last = std::chrono::duration<double>(now - last_).count();
  if (!last && since_last < (tty_ ? 0.1 : 5.0)) return;
  last_ = now;
  const double el = std::chrono::duration<double>(now - start_).count();
  const double rate = el > 0 ? done / el : 0;
  char bar[41] = {0};
  const int width = 30;
  int fill = total ? static_cast<int>(width * static_cast<double>(done) / total) : 0;
  if (fill > width) fill = width;
  for (int i = 0; i < width; ++i) bar[i] = i < fill ? '=' : (i == fill ? '>' : ' ');
  bar[width] = 0;
  char eta[32] = "";
  if (total && rate > 0 && done < total) std::snprintf(eta, sizeof eta, " ETA %.0fs", (total - done) / rate);
  if (total)
    std::fprintf(stderr, "%s%-6s %zu/%zu [%s] %.1f/s%s%s", tty_ ? "\r" : "", stage.c_str(), done, total, bar, rate, eta,
                 tty_ ? "   " : "\n");
  else
    std::fprintf(stderr, "%s%-6s %zu %.1f/s%s", tty_ ? "\r" : "", stage.c_str(), done, rate, tty_ ? "   " : "\n");
  open_ = tty_;
  std::fflush(stderr);
}

void ProgressBar::finish_line() {
  if (open_) std::fputc('\n', stderr);
  open_ = false;
}

#include "temporal/steal.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>
#include <thread>

#include "frontier_seg/error.hpp"
#include "io/atomic_file.hpp"

namespace frontier_seg {

bool worth_stealing(const Pace& victim, std::size_t stop, double now, double own_left, double own_spf) {
  if (victim.spf <= 0 || own_spf <= 0 || stop <= victim.next + 1) return false;  // the victim may be on `next` now
  // The frame must arrive before the victim would have finished it itself: the top of a run
  // belongs to its owner's last window, whose k-means (`after`) waits for every frame. Measured:
  // without this, at window 40 on 2 ranks the thief took 8-13 frames and the job ended later.
  // A quarter frame of margin: a stolen frame also costs its hand-over files, and paces are noisy.
  const double victim_frames_end = victim.at + static_cast<double>(stop - victim.next) * victim.spf;
  return now + 1.25 * own_spf < victim_frames_end && now + (own_left + 1.25) * own_spf < victim_frames_end + victim.after * victim.spf;
}

bool StealBoard::claim(std::size_t i) const {
  const std::string path = dir_ + "/claim." + std::to_string(i);
  const int fd = ::open(path.c_str(), O_CREAT | O_EXCL | O_WRONLY | O_CLOEXEC, 0644);
  if (fd >= 0) {
    ::close(fd);
    return true;
  }
  if (errno == EEXIST) return false;
  throw Error(ErrorKind::Output, path, std::string("cannot create a frame claim: ") + std::strerror(errno));
}

bool StealBoard::claimed(std::size_t i) const { return ::access((dir_ + "/claim." + std::to_string(i)).c_str(), F_OK) == 0; }

void StealBoard::publish(int rank, const Pace& p) const {
  char text[128];
  std::snprintf(text, sizeof text, "%.6f %zu %.6f %.3f\n", p.at, p.next, p.spf, p.after);
  write_text_atomic(dir_ + "/pace." + std::to_string(rank), text);
}

bool StealBoard::read(int rank, Pace& p) const {
  std::ifstream f(dir_ + "/pace." + std::to_string(rank));
  Pace q;
  if (!(f >> q.at >> q.next >> q.spf >> q.after)) return false;  // not yet published (renames are atomic)
  p = q;
  return true;
}

void WorkStealing::frame_done(Clock::time_point t0, double excluded) {
  if (delay_s_ > 0) std::this_thread::sleep_for(std::chrono::duration<double>(delay_s_));
  busy_s_ += std::chrono::duration<double>(Clock::now() - t0).count() - excluded;
  ++computed_;
}

void WorkStealing::publish(std::size_t next, double after) const {
  if (on_) board_.publish(rank_, {wall_seconds(), next, spf(), after});
}

void WorkStealing::take(bool from_prev, double own_left, bool wait, const std::function<void(std::size_t)>& compute,
                        const std::function<bool()>& aborted) {
  if (!on_) return;
  Run& run = from_prev ? prev_ : next_;
  const int victim = from_prev ? rank_ - 1 : rank_ + 1;
  Pace p;
  for (;;) {
    if (run.stop <= run.lo) return;
    if (board_.read(victim, p)) break;
    if (!wait) return;
    if (aborted && aborted()) throw Error(ErrorKind::Interrupted, "", "interrupted");
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  while (run.stop > run.lo && board_.read(victim, p) && worth_stealing(p, run.stop, wall_seconds(), own_left, spf()) &&
         board_.claim(run.stop - 1)) {
    --run.stop;
    compute(run.stop);
    ++taken_;
  }
}

double wall_seconds() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

}  // namespace frontier_seg

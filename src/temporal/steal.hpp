#pragma once
// Work stealing between neighbouring ranks of `mpirun -np N segment`. The split of shard.hpp is
// right for ranks of equal speed, but two vCPUs of one VM ran 25 % apart for whole runs (features
// 42 vs 32 ms per frame), and which one is slow changes from run to run, so no split made up front
// can hold. Each rank computes its run of frames (its block, in order) and publishes its pace after
// every frame; a rank with time to spare takes frames from the far end of a slower neighbour's
// run, one at a time, while that ends the job sooner. Every frame of a run is claimed (an O_EXCL
// file) before it is computed, so each is computed exactly once whoever is faster; stolen frames
// reach their window's owner through the hand-over files of run.cpp, and since a frame's features
// do not depend on who computed them the labels never change.
#include <chrono>
#include <cstddef>
#include <functional>
#include <string>

namespace frontier_seg {

/// What a rank publishes after each frame of its run.
struct Pace {
  double at = 0;         ///< wall clock of the publication (seconds since the epoch)
  std::size_t next = 0;  ///< the next frame of its run
  double spf = 0;        ///< its seconds per frame so far
  double after = 0;      ///< its work after the run ends, in frames (local k-means of its open windows)
};

/// Whether a thief with `own_left` frames of work left at `own_spf` seconds each should, at time
/// `now`, take frame stop - 1 from a victim whose run ends at `stop` (after the frames taken so
/// far): yes while the frame arrives before the victim would have computed it and the thief, with
/// that frame, still ends before the victim would.
bool worth_stealing(const Pace& victim, std::size_t stop, double now, double own_left, double own_spf);

/// Claim files and pace records in a folder all ranks see (the cache's hand-over folder).
class StealBoard {
 public:
  explicit StealBoard(std::string dir) : dir_(std::move(dir)) {}
  /// Claims frame i; false when another rank claimed it first (O_CREAT | O_EXCL: atomic on local
  /// filesystems and NFSv3+). Throws Error(Output) when the folder cannot be written.
  bool claim(std::size_t i) const;
  bool claimed(std::size_t i) const;
  void publish(int rank, const Pace& p) const;
  /// The last pace `rank` published; false before its first.
  bool read(int rank, Pace& p) const;

 private:
  std::string dir_;
};

/// The wall clock in seconds since the epoch: paces are compared across processes.
double wall_seconds();

/// One rank's side of it: its pace, its claims, and the frames it takes from the far ends of its
/// neighbours' runs. Off (no claims, no paces) where frames cannot move.
class WorkStealing {
 public:
  using Clock = std::chrono::steady_clock;
  /// A neighbour's claimable frames [lo, stop): its own run; stop follows the frames taken.
  struct Run {
    std::size_t lo = 0, stop = 0;
  };
  WorkStealing(std::string dir, int rank, bool on, Run prev, Run next, double test_delay_s = 0)
      : board_(std::move(dir)), rank_(rank), on_(on), prev_(prev), next_(next), delay_s_(test_delay_s) {}
  bool on() const { return on_; }
  /// Books a frame this rank computed since t0, less `excluded` seconds (its windows' k-means).
  void frame_done(Clock::time_point t0, double excluded = 0);
  double spf() const { return computed_ ? busy_s_ / static_cast<double>(computed_) : 0.0; }
  /// After each frame of the run: the next frame, and the k-means still ahead (in frames).
  void publish(std::size_t next, double after) const;
  /// Claims frame i of this rank's run before computing it; false when a neighbour has it.
  bool claim(std::size_t i) const { return !on_ || board_.claim(i); }
  /// Takes frames from the far end of the previous (`from_prev`) or next rank's run while that
  /// ends the job sooner; `own_left`: this rank's own work left, in frames; `compute(i)` computes
  /// frame i and hands it over. With `wait`, a neighbour that has not published its pace yet (its
  /// first frame can take longer than this rank's whole run) is waited for: every rank publishes
  /// when its run ends. Throws Error(Interrupted) when `aborted()` says so while waiting.
  void take(bool from_prev, double own_left, bool wait, const std::function<void(std::size_t)>& compute,
            const std::function<bool()>& aborted);
  /// Frames taken from neighbours so far.
  std::size_t taken() const { return taken_; }

 private:
  StealBoard board_;
  int rank_;
  bool on_;
  Run prev_, next_;
  double delay_s_;
  double busy_s_ = 0;
  std::size_t computed_ = 0, taken_ = 0;
};

}  // namespace frontier_seg

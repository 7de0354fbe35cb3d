#pragma once
// One persistent helper thread that runs a job beside the caller (the pipeline overlaps SLICO of a
// frame with the backbone on the same frame). submit() then wait(); wait() rethrows what the job
// threw. Not reentrant: one job at a time.
#include <condition_variable>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>

namespace frontier_seg {

class StageWorker {
 public:
  StageWorker();
  ~StageWorker();
  StageWorker(const StageWorker&) = delete;
  StageWorker& operator=(const StageWorker&) = delete;

  /// Starts `job` on the helper thread. A previous job must have been waited for.
  void submit(std::function<void()> job);
  /// Blocks until the submitted job has finished; rethrows its exception. No-op without a job.
  void wait();

 private:
  void loop();
  std::mutex m_;
  std::condition_variable cv_;
  std::function<void()> job_;
  bool busy_ = false, stop_ = false;
  std::exception_ptr error_;
  std::thread thread_;
};

}  // namespace frontier_seg

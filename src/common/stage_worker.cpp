#include "common/stage_worker.hpp"

namespace frontier_seg {

StageWorker::StageWorker() : thread_([this] { loop(); }) {}

StageWorker::~StageWorker() {
  {
    std::unique_lock<std::mutex> lk(m_);
    cv_.wait(lk, [this] { return !busy_; });
    stop_ = true;
  }
  cv_.notify_all();
  thread_.join();
}

void StageWorker::submit(std::function<void()> job) {
  {
    std::lock_guard<std::mutex> lk(m_);
    job_ = std::move(job);
    busy_ = true;
    error_ = nullptr;
  }
  cv_.notify_all();
}

void StageWorker::wait() {
  std::unique_lock<std::mutex> lk(m_);
  cv_.wait(lk, [this] { return !busy_; });
  if (error_) {
    std::exception_ptr e = error_;
    error_ = nullptr;
    std::rethrow_exception(e);
  }
}

void StageWorker::loop() {
  for (;;) {
    std::function<void()> job;
    {
      std::unique_lock<std::mutex> lk(m_);
      cv_.wait(lk, [this] { return stop_ || (busy_ && job_); });
      if (stop_) return;
      job = std::move(job_);
      job_ = nullptr;
    }
    std::exception_ptr err;
    try {
      job();
    } catch (...) {
      err = std::current_exception();
    }
    {
      std::lock_guard<std::mutex> lk(m_);
      error_ = err;
      busy_ = false;
    }
    cv_.notify_all();
  }
}

}  // namespace frontier_seg

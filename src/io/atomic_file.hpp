#pragma once
// Every output goes through here: written under a temporary name in the target folder, then
// renamed, so a crash or a full disk never leaves a half-written file under its final name.
#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace frontier_seg {

/// A file written piece by piece under a temporary name and renamed into place by commit():
/// readers see the old file or the whole new one; destroyed before commit(), it leaves nothing.
/// Every failure throws Error(Output) naming `path`.
class AtomicFileWriter {
 public:
  explicit AtomicFileWriter(const std::string& path);
  ~AtomicFileWriter();
  AtomicFileWriter(const AtomicFileWriter&) = delete;
  AtomicFileWriter& operator=(const AtomicFileWriter&) = delete;
  void write(const void* bytes, std::size_t size);
  void write(const std::string& text) { write(text.data(), text.size()); }
  void commit();

 private:
  [[noreturn]] void fail(const std::string& what);
  std::string path_, tmp_;
  int fd_ = -1;
};

/// Writes `bytes` to `path` atomically; throws Error(Output) naming the path on failure.
void write_file_atomic(const std::string& path, const void* bytes, std::size_t size);
void write_text_atomic(const std::string& path, const std::string& text);
/// Encodes by the extension of `path` (encode_image: cv::imencode's output), then writes atomically.
void write_image_atomic(const std::string& path, const cv::Mat& image,
                        const std::vector<int>& encode_params = {});
/// Reads a whole file; throws Error(Input) when it cannot.
std::string read_file(const std::string& path);
/// Creates `dir` (and parents); throws Error(Output) when it cannot or it is not writable.
void ensure_writable_dir(const std::string& dir);

}  // namespace frontier_seg

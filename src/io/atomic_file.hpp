#pragma once
// Every output goes through here: written under a temporary name in the target folder, then
// renamed, so a crash or a full disk never leaves a half-written file under its final name.
#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace frontier_seg {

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

#pragma once
// .npy (NumPy format 1.0) float32 arrays: written by `features`, read by tests.
#include <cstddef>
#include <string>
#include <vector>

namespace frontier_seg {

/// Writes a C-order float32 array atomically.
void write_npy(const std::string& path, const std::vector<std::size_t>& shape, const float* data);
/// Serialises to bytes (header + data).
std::string npy_bytes(const std::vector<std::size_t>& shape, const float* data);
/// Parses a little-endian float32 C-order .npy; throws Error(Input) naming `path` when malformed.
std::vector<float> parse_npy(const std::string& bytes, std::vector<std::size_t>& shape, const std::string& path);
std::vector<float> read_npy(const std::string& path, std::vector<std::size_t>& shape);

}  // namespace frontier_seg

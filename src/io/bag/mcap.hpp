#pragma once
// MCAP (https://mcap.dev/spec) writer for the label bags; the reader is open_mcap() in
// bag_reader.hpp. Written to a temporary file and renamed on close(): never half a bag.
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "io/bag/bytes.hpp"

namespace frontier_seg::bag {

class McapWriter {
 public:
  /// Opens `path` (through a temporary name beside it). Throws Error(Output).
  explicit McapWriter(const std::string& path, std::size_t chunk_bytes = 4 << 20);
  ~McapWriter();  // without close(): removes the temporary file
  /// A ros2msg schema; returns its id.
  std::uint16_t add_schema(const std::string& name, const std::string& text);
  /// A CDR channel on `topic`; returns its id.
  std::uint16_t add_channel(std::uint16_t schema, const std::string& topic);
  void write(std::uint16_t channel, std::uint64_t log_time, std::uint64_t publish_time, const Bytes& data);
  /// Flushes the last chunk, writes the summary, indexes and footer, and renames into place.
  void close();

 private:
  void flush_chunk();
  void write_definitions();
  bool definitions_written_ = false;
  void out(const Bytes& b);
  std::string path_, tmp_;
  std::FILE* f_ = nullptr;
  std::uint64_t written_ = 0;
  std::uint32_t data_crc_ = 0;
  std::size_t chunk_bytes_;
  Bytes chunk_, schemas_, channels_;  // schema/channel records, repeated in the summary
  std::uint64_t chunk_start_ = UINT64_MAX, chunk_end_ = 0;
  std::map<std::uint16_t, std::vector<std::pair<std::uint64_t, std::uint64_t>>> chunk_index_;  // channel -> (time, offset)
  std::vector<Bytes> chunk_indexes_;
  std::map<std::uint16_t, std::uint64_t> counts_;
  std::map<std::uint16_t, std::uint32_t> seq_;
  std::uint64_t first_ = UINT64_MAX, last_ = 0, messages_ = 0;
  std::uint16_t n_schemas_ = 0, n_channels_ = 0;
};

}  // namespace frontier_seg::bag

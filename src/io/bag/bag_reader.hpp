#pragma once
// One interface over the bag kinds we read (MCAP, ROS 1 bag 2.0, rosbag2 sqlite3, rosbag2
// folders): the topic list, then one topic's messages in log-time order, pulled lazily so memory
// stays at a few chunks whatever the bag's size.
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "io/bag/bytes.hpp"

namespace frontier_seg::bag {

struct TopicInfo {
  std::string name, type;
  std::string encoding;  ///< "cdr" (ROS 2) or "ros1"
  std::uint64_t count = 0;
};

struct BagMessage {
  std::uint64_t log_time = 0;  ///< ns
  std::shared_ptr<const Bytes> owner;  ///< keeps `data` alive (a chunk, a row)
  const std::uint8_t* data = nullptr;
  std::size_t size = 0;
};

class BagReader {
 public:
  virtual ~BagReader() = default;
  /// Every topic with its type and message count (may read the whole bag when it has no index).
  virtual std::vector<TopicInfo> topics() = 0;
  /// Starts (again) from the beginning, yielding only `topic`'s messages.
  virtual void select(const std::string& topic) = 0;
  virtual bool next(BagMessage& m) = 0;
  /// Moves past up to n of the selected topic's next messages; returns how many it passed (fewer
  /// only at the end). Indexed bags pass whole chunks from their index without reading them.
  virtual std::uint64_t skip(std::uint64_t n);
  /// True where skip() reads little more than the bag's index (a rank starting at its block, a
  /// neighbour taking frames): indexed ROS 1 and MCAP files, sqlite3 files.
  virtual bool seekable() const { return false; }
  virtual std::string format() const = 0;
};

/// Adds `t` to `topics`, or its count to the entry of the same name (one topic over several
/// channels or connections, or over the files of a split bag).
void merge_topic(std::vector<TopicInfo>& topics, const TopicInfo& t);

/// True for *.bag, *.mcap, *.db3 and folders holding a rosbag2 metadata.yaml.
bool is_bag_path(const std::string& path);
/// Opens any of them; throws Error(Input) naming the file on bad magic or a corrupt index.
std::unique_ptr<BagReader> open_bag(const std::string& path);
std::unique_ptr<BagReader> open_mcap(std::unique_ptr<ByteSource> src);
std::unique_ptr<BagReader> open_ros1(std::unique_ptr<ByteSource> src);
std::unique_ptr<BagReader> open_db3(const std::string& path);
/// For the fuzzer: the messages of a db3 `messages.data` blob as a topic of `type`.
void decode_db3_blob(const std::string& type, const std::uint8_t* p, std::size_t n);

/// Merges chunks into one log-time order, loading a chunk only when its first message could be
/// next (chunks overlap in time in multi-camera bags): memory is the chunks that overlap.
class ChunkMerger {
 public:
  struct Chunk {
    std::uint64_t start_time;
    std::function<std::vector<BagMessage>()> load;  ///< that chunk's messages of the topic
    std::uint64_t end_time = UINT64_MAX;
    /// How many messages load() would return, from the bag's index without loading (-1: unknown).
    std::function<std::int64_t()> count = nullptr;
  };
  void reset(std::vector<Chunk> chunks);
  bool next(BagMessage& m);
  /// next() n times, except that a chunk whose messages all come before every later chunk's
  /// (it ends before the next starts, nothing loaded is pending) and whose count is known is
  /// passed without loading it. Returns the messages passed.
  std::uint64_t skip(std::uint64_t n);

 private:
  struct Loaded {
    std::vector<BagMessage> msgs;
    std::size_t pos = 0;
  };
  std::vector<Chunk> chunks_;
  std::size_t next_chunk_ = 0;
  std::vector<Loaded> loaded_;  // indexed by chunk
};

}  // namespace frontier_seg::bag

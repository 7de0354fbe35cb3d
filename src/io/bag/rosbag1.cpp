// ROS 1 bag format 2.0 (http://wiki.ros.org/Bags/Format/2.0): our own reader. Debian's
// librosbag-storage-dev would bring boost, console_bridge and roscpp_serialization and still need
// generated sensor_msgs headers to decode; the format is a handful of record types over the same
// bz2/lz4 libraries we link anyway, and our reader streams chunk by chunk through the ChunkMerger
// like the MCAP one.
#include <algorithm>
#include <map>
#include <set>

#include "io/bag/bag_reader.hpp"

namespace frontier_seg::bag {

namespace {

constexpr char kMagic[] = "#ROSBAG V2.0\n";
constexpr std::size_t kMagicLen = 13;
enum Op : std::uint8_t { kMsgData = 0x02, kBagHeader = 0x03, kIndexData = 0x04, kChunk = 0x05, kChunkInfo = 0x06, kConnection = 0x07 };

using Fields = std::map<std::string, std::string>;

Fields parse_fields(const std::uint8_t* p, std::size_t n, const std::string& file, const std::string& where) {
  Cursor c(p, n, file);
  Fields f;
  while (c.left() > 0) {
    const std::uint32_t len = c.u32();
    if (len > c.left()) c.fail("truncated header field in " + where);
    const std::string kv = c.str(len);
    const std::size_t eq = kv.find('=');
    if (eq == std::string::npos) c.fail("header field without '=' in " + where);
    f[kv.substr(0, eq)] = kv.substr(eq + 1);
  }
  return f;
}

template <class T> T field(const Fields& f, const char* name, const std::string& file, const std::string& where) {
  auto it = f.find(name);
  if (it == f.end() || it->second.size() < sizeof(T))
    throw Error(ErrorKind::Input, file, std::string("record in ") + where + " lacks its '" + name + "' field");
  T v;
  std::memcpy(&v, it->second.data(), sizeof(T));
  return v;
}

std::uint64_t ros_time(const Fields& f, const char* name, const std::string& file, const std::string& where) {
  const std::uint64_t t = field<std::uint64_t>(f, name, file, where);
  return (t & 0xffffffffu) * 1000000000ull + (t >> 32);  // secs, then nsecs
}

struct Conn {
  std::string topic, type;
};

class Ros1Reader : public BagReader {
 public:
  explicit Ros1Reader(std::unique_ptr<ByteSource> src) : src_(std::move(src)), file_(src_->name()) {
    const std::uint64_t size = src_->size();
    if (size < kMagicLen) throw Error(ErrorKind::Input, file_, "not a ROS 1 bag: shorter than its magic");
    Bytes m = src_->read(0, kMagicLen);
    if (std::string(m.begin(), m.end()) != kMagic) {
      if (std::string(m.begin(), m.begin() + 9) == "#ROSBAG V")
        throw Error(ErrorKind::Input, file_, "ROS bag version " + std::string(m.begin() + 9, m.end() - 1) + " is not supported (expected 2.0)");
      throw Error(ErrorKind::Input, file_, "not a ROS 1 bag (bad magic; expected '#ROSBAG V2.0')");
    }
    std::uint64_t off = kMagicLen;
    Fields h;
    Bytes data;
    read_record(off, h, data, false);
    if (op_of(h, off) != kBagHeader) throw Error(ErrorKind::Input, file_, "ROS 1 bag does not start with a bag header record");
    first_record_ = off;
    const std::uint64_t index_pos = field<std::uint64_t>(h, "index_pos", file_, "the bag header");
    if (index_pos >= first_record_ && index_pos < size) read_index(index_pos);
  }

  std::string format() const override { return "ros1"; }

  std::vector<TopicInfo> topics() override {
    if (!indexed_) {
      counts_.clear();
      std::uint64_t off = first_record_;
      std::vector<BagMessage> msgs;
      std::vector<std::uint32_t> conns;
      try {
        while (off < src_->size()) stream_record(off, nullptr, msgs, conns), msgs.clear();
      } catch (const Error&) {
        // A cut or corrupt tail: count what precedes it; reading reports the error at its message.
      }
      for (std::uint32_t c : conns) ++counts_[c];
    }
    std::vector<TopicInfo> out;
    for (const auto& [id, c] : conns_) merge_topic(out, {c.topic, c.type, "ros1", counts_.count(id) ? counts_.at(id) : 0});
    return out;
  }

  void select(const std::string& topic) override {
    topic_ = topic;
    std::set<std::uint32_t> ids;
    for (const auto& [id, c] : conns_)
      if (c.topic == topic) ids.insert(id);
    stream_off_ = first_record_;
    buf_.clear();
    pos_ = 0;
    if (indexed_) {
      std::vector<ChunkMerger::Chunk> use;
      for (const auto& ci : chunk_infos_) {
        bool has = false;
        for (std::uint32_t id : ids) has = has || ci.conns.count(id);
        if (!has) continue;
        std::int64_t n = 0;
        for (std::uint32_t id : ids) n += ci.conns.count(id) ? static_cast<std::int64_t>(ci.conns.at(id)) : 0;
        use.push_back({ci.start, [this, ci, ids] { return load_chunk(ci.pos, &ids); }, ci.end, [n] { return n; }});
      }
      merger_.reset(std::move(use));
    }
  }

  std::uint64_t skip(std::uint64_t n) override { return indexed_ ? merger_.skip(n) : BagReader::skip(n); }
  bool seekable() const override { return indexed_; }

  bool next(BagMessage& m) override {
    if (indexed_) return merger_.next(m);
    for (;;) {
      if (pos_ < buf_.size()) {
        m = std::move(buf_[pos_++]);
        return true;
      }
      buf_.clear();
      pos_ = 0;
      if (stream_off_ >= src_->size()) return false;
      std::vector<std::uint32_t> conns;
      const std::uint64_t before = stream_off_;
      try {
        stream_record(stream_off_, &topic_, buf_, conns);
      } catch (const Error&) {
        if (stream_off_ == before) stream_off_ = src_->size();  // cannot step past it: the rest is unreadable
        throw;
      }
    }
  }

 private:
  struct ChunkInfo {
    std::uint64_t pos = 0, start = 0, end = UINT64_MAX;
    std::map<std::uint32_t, std::uint32_t> conns;  // connection -> its messages in the chunk
  };

  std::uint8_t op_of(const Fields& f, std::uint64_t off) const {
    auto it = f.find("op");
    if (it == f.end() || it->second.size() != 1)
      throw Error(ErrorKind::Input, file_, "record at offset " + std::to_string(off) + " has no op field");
    return static_cast<std::uint8_t>(it->second[0]);
  }

  // Reads the record at `off` (advancing it); the data only when `want_data`.
  void read_record(std::uint64_t& off, Fields& h, Bytes& data, bool want_data) {
    const std::string where = "record at offset " + std::to_string(off);
    const std::uint64_t size = src_->size();
    auto u32_at = [&](std::uint64_t o) {
      if (o + 4 > size) throw Error(ErrorKind::Input, file_, "truncated ROS 1 bag: " + where + " is cut off");
      Bytes b = src_->read(o, 4);
      std::uint32_t v;
      std::memcpy(&v, b.data(), 4);
      return v;
    };
    const std::uint32_t hlen = u32_at(off);
    if (hlen > size - off - 4) throw Error(ErrorKind::Input, file_, "truncated ROS 1 bag: " + where + " header is cut off");
    Bytes hb = src_->read(off + 4, hlen);
    h = parse_fields(hb.data(), hb.size(), file_, where);
    const std::uint32_t dlen = u32_at(off + 4 + hlen);
    if (dlen > size - off - 8 - hlen) throw Error(ErrorKind::Input, file_, "truncated ROS 1 bag: " + where + " data is cut off");
    if (want_data) data = src_->read(off + 8 + hlen, dlen);
    off += 8 + std::uint64_t(hlen) + dlen;
  }

  void add_connection(const Fields& h, const std::uint8_t* p, std::size_t n, const std::string& where) {
    const std::uint32_t id = field<std::uint32_t>(h, "conn", file_, where);
    const Fields d = parse_fields(p, n, file_, where);
    Conn c;
    auto t = h.find("topic");
    c.topic = t != h.end() ? t->second : (d.count("topic") ? d.at("topic") : "");
    c.type = d.count("type") ? d.at("type") : "";
    conns_[id] = c;
  }

  void read_index(std::uint64_t off) {
    const std::uint64_t size = src_->size();
    while (off < size) {
      Fields h;
      Bytes data;
      const std::uint64_t here = off;
      read_record(off, h, data, true);
      const std::string where = "record at offset " + std::to_string(here);
      const std::uint8_t op = op_of(h, here);
      if (op == kConnection) {
        add_connection(h, data.data(), data.size(), where);
      } else if (op == kChunkInfo) {
        ChunkInfo ci;
        ci.pos = field<std::uint64_t>(h, "chunk_pos", file_, where);
        ci.start = ros_time(h, "start_time", file_, where);
        if (h.count("end_time")) ci.end = ros_time(h, "end_time", file_, where);  // absent: never passed unread
        if (ci.pos < first_record_ || ci.pos >= size) throw Error(ErrorKind::Input, file_, "chunk info " + where + " points outside the bag");
        Cursor c(data.data(), data.size(), file_);
        while (c.left() >= 8) {
          const std::uint32_t conn = c.u32(), count = c.u32();
          ci.conns[conn] += count;
          counts_[conn] += count;
        }
        chunk_infos_.push_back(ci);
      }
    }
    indexed_ = !chunk_infos_.empty() || !conns_.empty();
  }

  std::shared_ptr<const Bytes> decompress_chunk(const Fields& h, const Bytes& data, std::uint64_t off) {
    const std::string where = "chunk at offset " + std::to_string(off);
    auto it = h.find("compression");
    const std::string comp = it == h.end() ? "none" : it->second;
    const std::uint32_t usize = field<std::uint32_t>(h, "size", file_, where);
    if (comp == "none") {
      if (usize != data.size())
        throw Error(ErrorKind::Input, file_, where + " states " + std::to_string(usize) + " bytes, holds " + std::to_string(data.size()));
      return std::make_shared<const Bytes>(data);
    }
    if (comp == "bz2") return std::make_shared<const Bytes>(bz2_decompress(data.data(), data.size(), usize, file_));
    if (comp == "lz4") return std::make_shared<const Bytes>(lz4_frame_decompress(data.data(), data.size(), usize, file_));
    throw Error(ErrorKind::Input, file_, where + " uses unknown compression '" + comp + "' (supported: none, bz2, lz4)");
  }

  // The records of one chunk: messages of `ids` (all when null), connections registered.
  void walk_chunk(const std::shared_ptr<const Bytes>& recs, std::uint64_t chunk_off, const std::set<std::uint32_t>* ids,
                  const std::string* topic, std::vector<BagMessage>& out, std::vector<std::uint32_t>& conns) {
    Cursor c(recs->data(), recs->size(), file_);
    const std::string where = "chunk at offset " + std::to_string(chunk_off);
    while (c.left() > 0) {
      const std::uint32_t hlen = c.u32();
      if (hlen > c.left()) c.fail("truncated record header inside " + where);
      const Fields h = parse_fields(c.take(hlen), hlen, file_, where);
      const std::uint32_t dlen = c.u32();
      if (dlen > c.left()) c.fail("truncated record data inside " + where);
      const std::uint8_t* p = c.take(dlen);
      const std::uint8_t op = op_of(h, chunk_off);
      if (op == kConnection) {
        add_connection(h, p, dlen, where);
      } else if (op == kMsgData) {
        const std::uint32_t conn = field<std::uint32_t>(h, "conn", file_, where);
        if (ids && !ids->count(conn)) continue;
        if (topic && (!conns_.count(conn) || conns_.at(conn).topic != *topic)) continue;
        BagMessage m;
        m.log_time = ros_time(h, "time", file_, where);
        m.owner = recs;
        m.data = p;
        m.size = dlen;
        out.push_back(std::move(m));
        conns.push_back(conn);
      }
    }
  }

  std::vector<BagMessage> load_chunk(std::uint64_t pos, const std::set<std::uint32_t>* ids) {
    Fields h;
    Bytes data;
    std::uint64_t off = pos;
    read_record(off, h, data, true);
    if (op_of(h, pos) != kChunk) throw Error(ErrorKind::Input, file_, "chunk info points at offset " + std::to_string(pos) + ", which is not a chunk");
    auto recs = decompress_chunk(h, data, pos);
    std::vector<BagMessage> out;
    std::vector<std::uint32_t> conns;
    walk_chunk(recs, pos, ids, nullptr, out, conns);
    return out;
  }

  // Unindexed bag (its recorder died before writing the index): one record at a time.
  void stream_record(std::uint64_t& off, const std::string* topic, std::vector<BagMessage>& out, std::vector<std::uint32_t>& conns) {
    Fields h;
    Bytes data;
    const std::uint64_t here = off;
    read_record(off, h, data, true);
    const std::uint8_t op = op_of(h, here);
    const std::string where = "record at offset " + std::to_string(here);
    if (op == kChunk) {
      auto recs = decompress_chunk(h, data, here);
      const std::size_t first = out.size();
      walk_chunk(recs, here, nullptr, topic, out, conns);
      std::stable_sort(out.begin() + static_cast<std::ptrdiff_t>(first), out.end(),
                       [](const BagMessage& a, const BagMessage& b) { return a.log_time < b.log_time; });
    } else if (op == kConnection) {
      add_connection(h, data.data(), data.size(), where);
    }
  }

  std::unique_ptr<ByteSource> src_;
  std::string file_, topic_;
  std::uint64_t first_record_ = 0;
  bool indexed_ = false;
  std::map<std::uint32_t, Conn> conns_;
  std::map<std::uint32_t, std::uint64_t> counts_;
  std::vector<ChunkInfo> chunk_infos_;
  ChunkMerger merger_;
  std::uint64_t stream_off_ = 0;
  std::vector<BagMessage> buf_;
  std::size_t pos_ = 0;
};

}  // namespace

std::unique_ptr<BagReader> open_ros1(std::unique_ptr<ByteSource> src) { return std::make_unique<Ros1Reader>(std::move(src)); }

}  // namespace frontier_seg::bag

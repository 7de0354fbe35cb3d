// MCAP reader (open_mcap) and writer, per https://mcap.dev/spec.
#include "io/bag/mcap.hpp"

#include <unistd.h>
#include <zstd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <map>
#include <set>

#include "io/bag/bag_reader.hpp"

namespace fs = std::filesystem;

namespace frontier_seg::bag {

namespace {

constexpr std::uint8_t kMagic[8] = {0x89, 'M', 'C', 'A', 'P', 0x30, '\r', '\n'};
enum Op : std::uint8_t {
  kHeader = 0x01, kFooter = 0x02, kSchema = 0x03, kChannel = 0x04, kMessage = 0x05, kChunk = 0x06, kMessageIndex = 0x07,
  kChunkIndex = 0x08, kStatistics = 0x0B, kSummaryOffset = 0x0E, kDataEnd = 0x0F,
};
constexpr std::size_t kFooterRecord = 1 + 8 + 20;

std::string at(std::uint64_t off) { return "record at offset " + std::to_string(off); }

struct Channel {
  std::string topic, encoding;
  std::uint16_t schema = 0;
};
struct Schema {
  std::string name, encoding;
};
struct ChunkIdx {
  std::uint64_t start = 0, end = UINT64_MAX, offset = 0, length = 0;
  std::map<std::uint16_t, std::uint64_t> channels;  // channel -> its message index record's offset
};

// A chunk record's content -> its decompressed records, CRC checked.
std::shared_ptr<const Bytes> open_chunk(const std::uint8_t* p, std::size_t n, const std::string& file, std::uint64_t off) {
  Cursor c(p, n, file);
  c.u64();
  c.u64();
  const std::uint64_t usize = c.u64();
  const std::uint32_t crc = c.u32();
  const std::string comp = c.str(c.u32());
  const std::uint64_t len = c.u64();
  if (len > c.left()) c.fail("chunk " + at(off) + " states " + std::to_string(len) + " record bytes, holds " + std::to_string(c.left()));
  const std::uint8_t* data = c.take(static_cast<std::size_t>(len));
  Bytes out;
  const std::string what = file;
  if (comp.empty()) {
    out.assign(data, data + len);
    if (usize != len) c.fail("uncompressed chunk " + at(off) + " states size " + std::to_string(usize) + ", holds " + std::to_string(len));
  } else if (comp == "zstd") {
    out = zstd_decompress(data, static_cast<std::size_t>(len), static_cast<std::size_t>(usize), what);
  } else if (comp == "lz4") {
    out = lz4_frame_decompress(data, static_cast<std::size_t>(len), static_cast<std::size_t>(usize), what);
  } else {
    c.fail("chunk " + at(off) + " uses unknown compression '" + comp + "' (supported: none, zstd, lz4)");
  }
  if (crc != 0 && crc32_of(out.data(), out.size()) != crc) c.fail("chunk " + at(off) + ": CRC mismatch (corrupt data)");
  return std::make_shared<const Bytes>(std::move(out));
}

class McapReader : public BagReader {
 public:
  explicit McapReader(std::unique_ptr<ByteSource> src) : src_(std::move(src)), file_(src_->name()) {
    const std::uint64_t size = src_->size();
    std::uint8_t m[8] = {0};
    if (size < 8) throw Error(ErrorKind::Input, file_, "not an MCAP file: shorter than its magic");
    src_->read(0, 8, m);
    if (!std::equal(m, m + 8, kMagic)) throw Error(ErrorKind::Input, file_, "not an MCAP file (bad magic)");
    if (size < 8 + 9) throw Error(ErrorKind::Input, file_, "truncated MCAP: no header record");
    Bytes h = src_->read(8, 9);
    if (h[0] != kHeader) throw Error(ErrorKind::Input, file_, "MCAP does not start with a header record");
    read_summary();
  }

  std::string format() const override { return "mcap"; }

  std::vector<TopicInfo> topics() override {
    if (!have_counts_) {
      // No statistics: one streaming pass counts every channel.
      counts_.clear();
      Stream s(*this, {}, true);
      BagMessage msg;
      std::uint16_t ch = 0;
      try {
        while (s.next(msg, &ch)) ++counts_[ch];
      } catch (const Error&) {
        // A cut or corrupt tail: count what precedes it; reading the topic reports the error
        // at its message (and --skip-bad keeps the frames before it).
      }
      have_counts_ = true;
    }
    std::vector<TopicInfo> out;
    for (const auto& [id, c] : channels_) {
      TopicInfo t;
      t.name = c.topic;
      t.type = schemas_.count(c.schema) ? schemas_.at(c.schema).name : "";
      t.encoding = c.encoding;
      t.count = counts_.count(id) ? counts_.at(id) : 0;
      merge_topic(out, t);
    }
    return out;
  }

  void select(const std::string& topic) override {
    topic_ = topic;
    std::set<std::uint16_t> ids;
    for (const auto& [id, c] : channels_)
      if (c.topic == topic) ids.insert(id);
    if (!chunks_.empty()) {
      std::vector<ChunkMerger::Chunk> use;
      for (const ChunkIdx& ci : chunks_) {
        bool has = ci.channels.empty();
        for (std::uint16_t id : ids) has = has || ci.channels.count(id);
        if (!has) continue;
        use.push_back({ci.start, [this, ci, ids] { return load_chunk(ci, ids); }, ci.end, [this, ci, ids] { return count_in(ci, ids); }});
      }
      merger_.reset(std::move(use));
      stream_.reset();
    } else {
      stream_ = std::make_unique<Stream>(*this, topic, false);
    }
  }

  bool next(BagMessage& m) override {
    if (stream_) return stream_->next(m, nullptr);
    return merger_.next(m);
  }
  std::uint64_t skip(std::uint64_t n) override { return stream_ ? BagReader::skip(n) : merger_.skip(n); }
  bool seekable() const override { return !chunks_.empty(); }

 private:
  // Sequential reading from the first record: for files without a summary (a recorder that
  // died) and for counting. Channels met on the way are registered.
  class Stream {
   public:
    Stream(McapReader& r, std::string topic, bool all) : r_(r), topic_(std::move(topic)), all_(all) {
      Bytes m = r.src_->read(0, 8);
      crc_ = crc32_of(m.data(), m.size());
    }
    bool next(BagMessage& m, std::uint16_t* channel) {
      for (;;) {
        if (pos_ < buf_.size()) {
          if (channel) *channel = buf_ch_[pos_];
          m = std::move(buf_[pos_++]);
          return true;
        }
        buf_.clear();
        buf_ch_.clear();
        pos_ = 0;
        if (done_) return false;
        const std::uint64_t before = off_;
        try {
          read_record();
        } catch (const Error&) {
          if (off_ == before) done_ = true;  // cannot step past this record: the rest is unreadable
          throw;
        }
      }
    }

   private:
    void read_record() {
      const std::uint64_t size = r_.src_->size();
      if (off_ == size) {
        // Ended without footer: a recorder killed mid-write. Everything up to here is usable.
        done_ = true;
        return;
      }
      if (size - off_ < 9) throw Error(ErrorKind::Input, r_.file_, "truncated MCAP: partial " + at(off_));
      Bytes head = r_.src_->read(off_, 9);
      Cursor hc(head.data(), 9, r_.file_);
      const std::uint8_t op = hc.u8();
      const std::uint64_t len = hc.u64();
      if (len > size - off_ - 9)
        throw Error(ErrorKind::Input, r_.file_, "truncated MCAP: " + at(off_) + " states " + std::to_string(len) + " bytes, the file ends first");
      const std::uint64_t here = off_;
      if (op == kFooter) {
        done_ = true;
        return;
      }
      auto body = std::make_shared<Bytes>(r_.src_->read(off_ + 9, static_cast<std::size_t>(len)));
      off_ += 9 + len;
      if (op == kDataEnd) {
        Cursor c(body->data(), body->size(), r_.file_);
        const std::uint32_t want = c.u32();
        if (want != 0 && want != crc_) throw Error(ErrorKind::Input, r_.file_, "data section CRC mismatch (corrupt data)");
        done_ = true;
        return;
      }
      crc_ = crc32_of(head.data(), head.size(), crc_);
      crc_ = crc32_of(body->data(), body->size(), crc_);
      if (op == kChunk) {
        auto recs = open_chunk(body->data(), body->size(), r_.file_, here);
        std::vector<std::pair<std::uint64_t, std::size_t>> order;
        walk(recs, here);
        // Chunk messages in log-time order (file order among equal times).
        std::vector<std::size_t> idx(buf_.size());
        for (std::size_t i = 0; i < idx.size(); ++i) idx[i] = i;
        std::stable_sort(idx.begin(), idx.end(), [&](std::size_t a, std::size_t b) { return buf_[a].log_time < buf_[b].log_time; });
        std::vector<BagMessage> b2;
        std::vector<std::uint16_t> c2;
        for (std::size_t i : idx) b2.push_back(std::move(buf_[i])), c2.push_back(buf_ch_[i]);
        buf_.swap(b2);
        buf_ch_.swap(c2);
      } else {
        one(op, body, body->data(), body->size(), here);
      }
    }
    void walk(const std::shared_ptr<const Bytes>& recs, std::uint64_t chunk_off) {
      Cursor c(recs->data(), recs->size(), r_.file_);
      while (c.left() > 0) {
        const std::uint8_t op = c.u8();
        const std::uint64_t len = c.u64();
        if (len > c.left()) c.fail("truncated record inside chunk " + at(chunk_off));
        const std::uint8_t* p = c.take(static_cast<std::size_t>(len));
        one(op, recs, p, static_cast<std::size_t>(len), chunk_off);
      }
    }
    void one(std::uint8_t op, const std::shared_ptr<const Bytes>& owner, const std::uint8_t* p, std::size_t n, std::uint64_t off) {
      if (op == kSchema || op == kChannel) {
        r_.parse_definition(op, p, n, off);
        if (op == kChannel) {
          Cursor c(p, n, r_.file_);
          const std::uint16_t id = c.u16();
          if (r_.channels_.at(id).topic == topic_) ids_.insert(id);
        }
      } else if (op == kMessage) {
        Cursor c(p, n, r_.file_);
        const std::uint16_t ch = c.u16();
        c.u32();
        const std::uint64_t t = c.u64();
        c.u64();
        if (!all_ && !ids_.count(ch)) return;
        BagMessage m;
        m.log_time = t;
        m.owner = owner;
        m.size = c.left();
        m.data = c.take(m.size);
        buf_.push_back(std::move(m));
        buf_ch_.push_back(ch);
      }
    }
    McapReader& r_;
    std::string topic_;
    bool all_;
    std::set<std::uint16_t> ids_;
    std::uint64_t off_ = 8;
    std::uint32_t crc_ = 0;
    bool done_ = false;
    std::vector<BagMessage> buf_;
    std::vector<std::uint16_t> buf_ch_;
    std::size_t pos_ = 0;
  };

  void parse_definition(std::uint8_t op, const std::uint8_t* p, std::size_t n, std::uint64_t off) {
    Cursor c(p, n, file_);
    if (op == kSchema) {
      const std::uint16_t id = c.u16();
      Schema s;
      s.name = c.str(c.u32());
      s.encoding = c.str(c.u32());
      schemas_[id] = s;
    } else {
      const std::uint16_t id = c.u16();
      Channel ch;
      ch.schema = c.u16();
      ch.topic = c.str(c.u32());
      ch.encoding = c.str(c.u32());
      channels_[id] = ch;
    }
  }

  void read_summary() {
    const std::uint64_t size = src_->size();
    if (size < 8 + 9 + kFooterRecord + 8) return;
    Bytes tail = src_->read(size - 8 - kFooterRecord, kFooterRecord + 8);
    if (!std::equal(tail.end() - 8, tail.end(), kMagic)) return;  // no footer: streamed
    Cursor f(tail.data(), tail.size(), file_);
    if (f.u8() != kFooter || f.u64() != 20) throw Error(ErrorKind::Input, file_, "MCAP footer record is malformed");
    const std::uint64_t summary_start = f.u64();
    f.u64();  // summary offset start
    const std::uint32_t summary_crc = f.u32();
    const std::uint64_t footer_off = size - 8 - kFooterRecord;
    if (summary_start == 0) return;
    if (summary_start < 8 || summary_start > footer_off)
      throw Error(ErrorKind::Input, file_, "MCAP footer points its summary outside the file");
    Bytes sum = src_->read(summary_start, static_cast<std::size_t>(footer_off - summary_start));
    if (summary_crc != 0) {
      std::uint32_t crc = crc32_of(sum.data(), sum.size());
      crc = crc32_of(tail.data(), 1 + 8 + 8 + 8, crc);
      if (crc != summary_crc) throw Error(ErrorKind::Input, file_, "summary section CRC mismatch (corrupt data)");
    }
    Cursor c(sum.data(), sum.size(), file_);
    while (c.left() > 0) {
      const std::uint64_t roff = summary_start + c.pos();
      const std::uint8_t op = c.u8();
      const std::uint64_t len = c.u64();
      if (len > c.left()) c.fail("truncated summary " + at(roff));
      Cursor r(c.take(static_cast<std::size_t>(len)), static_cast<std::size_t>(len), file_);
      if (op == kSchema || op == kChannel) {
        parse_definition(op, sum.data() + (roff - summary_start) + 9, static_cast<std::size_t>(len), roff);
      } else if (op == kChunkIndex) {
        ChunkIdx ci;
        ci.start = r.u64();
        ci.end = r.u64();
        ci.offset = r.u64();
        ci.length = r.u64();
        const std::uint32_t mlen = r.u32();
        Cursor mi(r.take(mlen), mlen, file_);
        while (mi.left() > 0) {
          const std::uint16_t ch = mi.u16();
          ci.channels[ch] = mi.u64();
        }
        if (ci.offset < 8 || ci.offset > size || ci.length > size - ci.offset || ci.length < 9)
          c.fail("chunk index " + at(roff) + " points outside the file");
        chunks_.push_back(ci);
      } else if (op == kStatistics) {
        r.u64();
        r.u16();
        r.u32();
        r.u32();
        r.u32();
        r.u32();
        r.u64();
        r.u64();
        const std::uint32_t mlen = r.u32();
        Cursor mc(r.take(mlen), mlen, file_);
        while (mc.left() > 0) {
          const std::uint16_t ch = mc.u16();
          counts_[ch] = mc.u64();
        }
        have_counts_ = true;
      }
    }
  }

  // The chunk's messages of `ids` from its message index records (16 bytes per message), read
  // without the chunk; -1 where a record is missing or malformed (the chunk is then loaded).
  std::int64_t count_in(const ChunkIdx& ci, const std::set<std::uint16_t>& ids) {
    if (ci.channels.empty()) return -1;  // written without message indexes
    const std::uint64_t size = src_->size();
    std::int64_t n = 0;
    for (std::uint16_t id : ids) {
      auto it = ci.channels.find(id);
      if (it == ci.channels.end()) continue;
      const std::uint64_t off = it->second;
      // Each seek (a neighbour taking frames one at a time) passes the same chunks again.
      auto known = index_counts_.find(off);
      if (known == index_counts_.end()) {
        std::int64_t count = -1;
        if (off >= 8 && off <= size && size - off >= 1 + 8 + 2 + 4) {
          const Bytes h = src_->read(off, 1 + 8 + 2 + 4);
          Cursor c(h.data(), h.size(), file_);
          const std::uint8_t op = c.u8();
          const std::uint64_t len = c.u64();
          const std::uint16_t ch = c.u16();
          const std::uint32_t bytes = c.u32();
          if (op == kMessageIndex && ch == id && bytes % 16 == 0 && len >= 2 + 4 + std::uint64_t(bytes)) count = bytes / 16;
        }
        known = index_counts_.emplace(off, count).first;
      }
      if (known->second < 0) return -1;
      n += known->second;
    }
    return n;
  }

  std::vector<BagMessage> load_chunk(const ChunkIdx& ci, const std::set<std::uint16_t>& ids) {
    Bytes rec = src_->read(ci.offset, static_cast<std::size_t>(ci.length));
    Cursor h(rec.data(), rec.size(), file_);
    if (h.u8() != kChunk) h.fail("chunk index points at " + at(ci.offset) + ", which is not a chunk");
    const std::uint64_t len = h.u64();
    if (len != ci.length - 9) h.fail("chunk " + at(ci.offset) + " length disagrees with its index");
    auto recs = open_chunk(rec.data() + 9, rec.size() - 9, file_, ci.offset);
    std::vector<BagMessage> out;
    Cursor c(recs->data(), recs->size(), file_);
    while (c.left() > 0) {
      const std::uint8_t op = c.u8();
      const std::uint64_t rl = c.u64();
      if (rl > c.left()) c.fail("truncated record inside chunk " + at(ci.offset));
      const std::uint8_t* p = c.take(static_cast<std::size_t>(rl));
      if (op != kMessage) continue;
      Cursor m(p, static_cast<std::size_t>(rl), file_);
      const std::uint16_t ch = m.u16();
      if (!ids.count(ch)) continue;
      m.u32();
      BagMessage msg;
      msg.log_time = m.u64();
      m.u64();
      msg.owner = recs;
      msg.size = m.left();
      msg.data = m.take(msg.size);
      out.push_back(std::move(msg));
    }
    return out;
  }

  std::unique_ptr<ByteSource> src_;
  std::string file_, topic_;
  std::map<std::uint16_t, Schema> schemas_;
  std::map<std::uint16_t, Channel> channels_;
  std::map<std::uint16_t, std::uint64_t> counts_;
  bool have_counts_ = false;
  std::vector<ChunkIdx> chunks_;
  std::map<std::uint64_t, std::int64_t> index_counts_;  // message index record offset -> its messages (-1: unusable)
  ChunkMerger merger_;
  std::unique_ptr<Stream> stream_;
};

// Record encoding for the writer.
struct Rec {
  Bytes b;
  void u8(std::uint8_t v) { b.push_back(v); }
  void u16(std::uint16_t v) { raw(&v, 2); }
  void u32(std::uint32_t v) { raw(&v, 4); }
  void u64(std::uint64_t v) { raw(&v, 8); }
  void str(const std::string& s) {
    u32(static_cast<std::uint32_t>(s.size()));
    raw(s.data(), s.size());
  }
  void raw(const void* p, std::size_t n) {
    const auto* q = static_cast<const std::uint8_t*>(p);
    b.insert(b.end(), q, q + n);
  }
  // op + u64 length + content
  static Bytes wrap(std::uint8_t op, const Bytes& content) {
    Rec r;
    r.u8(op);
    r.u64(content.size());
    r.raw(content.data(), content.size());
    return std::move(r.b);
  }
};

}  // namespace

std::unique_ptr<BagReader> open_mcap(std::unique_ptr<ByteSource> src) { return std::make_unique<McapReader>(std::move(src)); }

McapWriter::McapWriter(const std::string& path, std::size_t chunk_bytes) : path_(path), chunk_bytes_(chunk_bytes) {
  const fs::path p(path);
  tmp_ = (p.parent_path() / ("." + p.filename().string() + ".tmp." + std::to_string(::getpid()))).string();
  f_ = std::fopen(tmp_.c_str(), "wb");
  if (!f_) throw Error(ErrorKind::Output, path, "cannot create the output bag (folder missing or not writable)");
  out(Bytes(kMagic, kMagic + 8));
  Rec h;
  h.str("ros2");
  h.str(std::string("frontier-seg ") + FS_VERSION);
  out(Rec::wrap(kHeader, h.b));
}

McapWriter::~McapWriter() {
  if (f_) {
    std::fclose(f_);
    std::remove(tmp_.c_str());
  }
}

void McapWriter::out(const Bytes& b) {
  if (b.empty()) return;
  if (std::fwrite(b.data(), 1, b.size(), f_) != b.size()) throw Error(ErrorKind::Output, path_, "write failed (disk full?)");
  written_ += b.size();
}

std::uint16_t McapWriter::add_schema(const std::string& name, const std::string& text) {
  const std::uint16_t id = ++n_schemas_;
  Rec r;
  r.u16(id);
  r.str(name);
  r.str("ros2msg");
  r.str(text);
  const Bytes rec = Rec::wrap(kSchema, r.b);
  schemas_.insert(schemas_.end(), rec.begin(), rec.end());
  return id;
}

std::uint16_t McapWriter::add_channel(std::uint16_t schema, const std::string& topic) {
  const std::uint16_t id = n_channels_++;
  Rec r;
  r.u16(id);
  r.u16(schema);
  r.str(topic);
  r.str("cdr");
  r.u32(0);  // no metadata
  const Bytes rec = Rec::wrap(kChannel, r.b);
  channels_.insert(channels_.end(), rec.begin(), rec.end());
  counts_[id] = 0;
  return id;
}

// Definitions go once into the data section before the first chunk (and again in the summary).
void McapWriter::write_definitions() {
  if (definitions_written_) return;
  out(schemas_);
  out(channels_);
  definitions_written_ = true;
}

void McapWriter::write(std::uint16_t channel, std::uint64_t log_time, std::uint64_t publish_time, const Bytes& data) {
  write_definitions();
  Rec r;
  r.u16(channel);
  r.u32(seq_[channel]++);
  r.u64(log_time);
  r.u64(publish_time);
  r.raw(data.data(), data.size());
  chunk_index_[channel].push_back({log_time, chunk_.size()});
  const Bytes rec = Rec::wrap(kMessage, r.b);
  chunk_.insert(chunk_.end(), rec.begin(), rec.end());
  chunk_start_ = std::min(chunk_start_, log_time);
  chunk_end_ = std::max(chunk_end_, log_time);
  first_ = std::min(first_, log_time);
  last_ = std::max(last_, log_time);
  ++counts_[channel];
  ++messages_;
  if (chunk_.size() >= chunk_bytes_) flush_chunk();
}

void McapWriter::flush_chunk() {
  if (chunk_.empty()) return;
  Bytes z(ZSTD_compressBound(chunk_.size()));
  const std::size_t zn = ZSTD_compress(z.data(), z.size(), chunk_.data(), chunk_.size(), 3);
  if (ZSTD_isError(zn)) throw Error(ErrorKind::Output, path_, "zstd compression failed");
  z.resize(zn);
  Rec c;
  c.u64(chunk_start_);
  c.u64(chunk_end_);
  c.u64(chunk_.size());
  c.u32(crc32_of(chunk_.data(), chunk_.size()));
  c.str("zstd");
  c.u64(z.size());
  c.raw(z.data(), z.size());
  const std::uint64_t chunk_off = written_;
  const Bytes crec = Rec::wrap(kChunk, c.b);
  out(crec);
  const std::uint64_t chunk_len = written_ - chunk_off;
  Rec offsets;
  const std::uint64_t index_start = written_;
  for (const auto& [ch, entries] : chunk_index_) {
    Rec mi;
    mi.u16(ch);
    mi.u32(static_cast<std::uint32_t>(entries.size() * 16));
    for (const auto& e : entries) mi.u64(e.first), mi.u64(e.second);
    offsets.u16(ch);
    offsets.u64(written_);
    out(Rec::wrap(kMessageIndex, mi.b));
  }
  Rec ci;
  ci.u64(chunk_start_);
  ci.u64(chunk_end_);
  ci.u64(chunk_off);
  ci.u64(chunk_len);
  ci.u32(static_cast<std::uint32_t>(offsets.b.size()));
  ci.raw(offsets.b.data(), offsets.b.size());
  ci.u64(written_ - index_start);
  ci.str("zstd");
  ci.u64(z.size());
  ci.u64(chunk_.size());
  chunk_indexes_.push_back(Rec::wrap(kChunkIndex, ci.b));
  chunk_.clear();
  chunk_index_.clear();
  chunk_start_ = UINT64_MAX;
  chunk_end_ = 0;
}

void McapWriter::close() {
  write_definitions();
  flush_chunk();
  std::fflush(f_);
  // The data section's CRC covers every byte from the leading magic up to Data End.
  {
    std::FILE* r = std::fopen(tmp_.c_str(), "rb");
    if (!r) throw Error(ErrorKind::Output, path_, "cannot re-read the bag to checksum it");
    std::uint32_t crc = 0;
    std::vector<std::uint8_t> buf(1 << 20);
    std::size_t n;
    while ((n = std::fread(buf.data(), 1, buf.size(), r)) > 0) crc = crc32_of(buf.data(), n, crc);
    std::fclose(r);
    data_crc_ = crc;
  }
  Rec de;
  de.u32(data_crc_);
  out(Rec::wrap(kDataEnd, de.b));
  const std::uint64_t summary_start = written_;
  Bytes summary;
  Rec offs;
  auto group = [&](std::uint8_t op, const Bytes& recs) {
    if (recs.empty()) return;
    offs.u8(op);
    offs.u64(summary_start + summary.size());
    offs.u64(recs.size());
    summary.insert(summary.end(), recs.begin(), recs.end());
  };
  group(kSchema, schemas_);
  group(kChannel, channels_);
  Rec st;
  st.u64(messages_);
  st.u16(n_schemas_);
  st.u32(n_channels_);
  st.u32(0);
  st.u32(0);
  st.u32(static_cast<std::uint32_t>(chunk_indexes_.size()));
  st.u64(messages_ ? first_ : 0);
  st.u64(messages_ ? last_ : 0);
  st.u32(static_cast<std::uint32_t>(counts_.size() * 10));
  for (const auto& [ch, n] : counts_) st.u16(ch), st.u64(n);
  group(kStatistics, Rec::wrap(kStatistics, st.b));
  Bytes cis;
  for (const Bytes& b : chunk_indexes_) cis.insert(cis.end(), b.begin(), b.end());
  group(kChunkIndex, cis);
  const std::uint64_t summary_offset_start = summary_start + summary.size();
  Bytes so;
  for (std::size_t i = 0; i < offs.b.size(); i += 17) {
    Bytes one(offs.b.begin() + i, offs.b.begin() + i + 17);
    const Bytes rec = Rec::wrap(kSummaryOffset, one);
    so.insert(so.end(), rec.begin(), rec.end());
  }
  Rec foot;
  foot.u8(kFooter);
  foot.u64(20);
  foot.u64(summary_start);
  foot.u64(summary_offset_start);
  std::uint32_t crc = crc32_of(summary.data(), summary.size());
  crc = crc32_of(so.data(), so.size(), crc);
  crc = crc32_of(foot.b.data(), foot.b.size(), crc);
  foot.u32(crc);
  out(summary);
  out(so);
  out(foot.b);
  out(Bytes(kMagic, kMagic + 8));
  if (std::fflush(f_) != 0 || ::fsync(::fileno(f_)) != 0) throw Error(ErrorKind::Output, path_, "flush failed (disk full?)");
  std::fclose(f_);
  f_ = nullptr;
  if (std::rename(tmp_.c_str(), path_.c_str()) != 0) {
    std::remove(tmp_.c_str());
    throw Error(ErrorKind::Output, path_, "cannot move the finished bag into place");
  }
}

}  // namespace frontier_seg::bag

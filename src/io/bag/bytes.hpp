#pragma once
// Bounds-checked little/big-endian reads over a byte range, and the random-access byte sources
// the bag readers pull from (a file by pread, or memory for the fuzzers). Every read past the end
// throws Error(Input) naming `what` (the bag and the place in it), never reads out of bounds.
#include <cstdint>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "frontier_seg/error.hpp"

namespace frontier_seg::bag {

using Bytes = std::vector<std::uint8_t>;

class Cursor {
 public:
  Cursor(const std::uint8_t* p, std::size_t n, std::string file, bool big_endian = false)
      : p_(p), n_(n), file_(std::move(file)), be_(big_endian) {}
  std::size_t pos() const { return pos_; }
  std::size_t size() const { return n_; }
  std::size_t left() const { return n_ - pos_; }
  void seek(std::size_t pos) {
    if (pos > n_) fail("offset past the end of the record");
    pos_ = pos;
  }
  void skip(std::size_t n) { need(n), pos_ += n; }
  void align(std::size_t a, std::size_t origin) {  // CDR: relative to the encapsulation's end
    const std::size_t rel = pos_ - origin;
    if (rel % a) skip(a - rel % a);
  }
  template <class T> T get() {
    need(sizeof(T));
    T v;
    if (be_) {
      std::uint8_t b[sizeof(T)];
      for (std::size_t i = 0; i < sizeof(T); ++i) b[i] = p_[pos_ + sizeof(T) - 1 - i];
      std::memcpy(&v, b, sizeof(T));
    } else {
      std::memcpy(&v, p_ + pos_, sizeof(T));
    }
    pos_ += sizeof(T);
    return v;
  }
  std::uint8_t u8() { return get<std::uint8_t>(); }
  std::uint16_t u16() { return get<std::uint16_t>(); }
  std::uint32_t u32() { return get<std::uint32_t>(); }
  std::uint64_t u64() { return get<std::uint64_t>(); }
  const std::uint8_t* take(std::size_t n) {
    need(n);
    const std::uint8_t* q = p_ + pos_;
    pos_ += n;
    return q;
  }
  std::string str(std::size_t n) {
    const std::uint8_t* q = take(n);
    return std::string(reinterpret_cast<const char*>(q), n);
  }
  [[noreturn]] void fail(const std::string& problem) const { throw Error(ErrorKind::Input, file_, problem); }
  void need(std::size_t n) const {
    if (n > n_ - pos_) fail("truncated: needs " + std::to_string(n) + " bytes at offset " + std::to_string(pos_) + ", " +
                            std::to_string(n_ - pos_) + " left");
  }
  const std::string& file() const { return file_; }

 private:
  const std::uint8_t* p_;
  std::size_t n_, pos_ = 0;
  std::string file_;
  bool be_;
};

/// Random access to a bag's bytes.
class ByteSource {
 public:
  virtual ~ByteSource() = default;
  virtual std::uint64_t size() const = 0;
  /// Exactly n bytes at offset; throws Error(Input) "truncated" when the source is shorter.
  virtual void read(std::uint64_t offset, std::size_t n, std::uint8_t* out) const = 0;
  Bytes read(std::uint64_t offset, std::size_t n) const {
    Bytes b(n);
    if (n) read(offset, n, b.data());
    return b;
  }
  const std::string& name() const { return name_; }

 protected:
  std::string name_;
};

std::unique_ptr<ByteSource> open_file_source(const std::string& path);
std::unique_ptr<ByteSource> memory_source(const std::uint8_t* data, std::size_t size, const std::string& name);

/// Chunk decompressors (Debian's libzstd, liblz4 frame format, libbz2); `out_size` is the size
/// the container states. Throw Error(Input) naming `file` on corrupt data or a size mismatch.
Bytes zstd_decompress(const std::uint8_t* p, std::size_t n, std::size_t out_size, const std::string& file);
Bytes lz4_frame_decompress(const std::uint8_t* p, std::size_t n, std::size_t out_size, const std::string& file);
Bytes bz2_decompress(const std::uint8_t* p, std::size_t n, std::size_t out_size, const std::string& file);
std::uint32_t crc32_of(const std::uint8_t* p, std::size_t n, std::uint32_t crc = 0);

}  // namespace frontier_seg::bag

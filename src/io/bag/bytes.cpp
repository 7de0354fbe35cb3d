#include "io/bag/bytes.hpp"

#include <bzlib.h>
#include <fcntl.h>
#include <lz4frame.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>
#include <zstd.h>

#include <cerrno>

namespace frontier_seg::bag {

namespace {

// A stated size beyond this is a corrupt header, not a chunk: refuse it before allocating.
#ifdef FUZZING_BUILD_MODE_UNSAFE_FOR_PRODUCTION
constexpr std::size_t kMaxChunk = std::size_t(64) << 20;
#else
constexpr std::size_t kMaxChunk = std::size_t(2) << 30;
#endif

void check_out_size(std::size_t out_size, const std::string& file) {
  if (out_size > kMaxChunk)
    throw Error(ErrorKind::Input, file, "chunk states an uncompressed size of " + std::to_string(out_size) + " bytes (corrupt)");
}

class FileSource : public ByteSource {
 public:
  explicit FileSource(const std::string& path) {
    name_ = path;
    fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd_ < 0) throw Error(ErrorKind::Input, path, std::string("cannot open: ") + std::strerror(errno));
    struct stat st{};
    if (::fstat(fd_, &st) != 0 || !S_ISREG(st.st_mode)) {
      ::close(fd_);
      throw Error(ErrorKind::Input, path, "not a regular file");
    }
    size_ = static_cast<std::uint64_t>(st.st_size);
  }
  ~FileSource() override { ::close(fd_); }
  std::uint64_t size() const override { return size_; }
  void read(std::uint64_t offset, std::size_t n, std::uint8_t* out) const override {
    if (offset > size_ || n > size_ - offset)
      throw Error(ErrorKind::Input, name_, "truncated: needs " + std::to_string(n) + " bytes at offset " + std::to_string(offset) +
                                               ", the file has " + std::to_string(size_));
    std::size_t done = 0;
    while (done < n) {
      const ssize_t r = ::pread(fd_, out + done, n - done, static_cast<off_t>(offset + done));
      if (r < 0 && errno == EINTR) continue;
      if (r <= 0) throw Error(ErrorKind::Input, name_, "read failed at offset " + std::to_string(offset + done));
      done += static_cast<std::size_t>(r);
    }
  }

 private:
  int fd_ = -1;
  std::uint64_t size_ = 0;
};

class MemorySource : public ByteSource {
 public:
  MemorySource(const std::uint8_t* p, std::size_t n, const std::string& name) : p_(p), n_(n) { name_ = name; }
  std::uint64_t size() const override { return n_; }
  void read(std::uint64_t offset, std::size_t n, std::uint8_t* out) const override {
    if (offset > n_ || n > n_ - offset)
      throw Error(ErrorKind::Input, name_, "truncated: needs " + std::to_string(n) + " bytes at offset " + std::to_string(offset));
    std::memcpy(out, p_ + offset, n);
  }

 private:
  const std::uint8_t* p_;
  std::size_t n_;
};

}  // namespace

std::unique_ptr<ByteSource> open_file_source(const std::string& path) { return std::make_unique<FileSource>(path); }
std::unique_ptr<ByteSource> memory_source(const std::uint8_t* data, std::size_t size, const std::string& name) {
  return std::make_unique<MemorySource>(data, size, name);
}

Bytes zstd_decompress(const std::uint8_t* p, std::size_t n, std::size_t out_size, const std::string& file) {
  check_out_size(out_size, file);
  Bytes out(out_size);
  const std::size_t r = ZSTD_decompress(out.data(), out.size(), p, n);
  if (ZSTD_isError(r)) throw Error(ErrorKind::Input, file, std::string("zstd chunk does not decompress: ") + ZSTD_getErrorName(r));
  if (r != out_size)
    throw Error(ErrorKind::Input, file, "zstd chunk decompresses to " + std::to_string(r) + " bytes, the chunk states " + std::to_string(out_size));
  return out;
}

Bytes lz4_frame_decompress(const std::uint8_t* p, std::size_t n, std::size_t out_size, const std::string& file) {
  check_out_size(out_size, file);
  Bytes out(out_size);
  LZ4F_dctx* ctx = nullptr;
  if (LZ4F_isError(LZ4F_createDecompressionContext(&ctx, LZ4F_VERSION))) throw Error(ErrorKind::Input, file, "lz4: no context");
  std::size_t in_pos = 0, out_pos = 0;
  std::size_t hint = 1;
  while (in_pos < n && hint != 0) {
    std::size_t src = n - in_pos, dst = out.size() - out_pos;
    hint = LZ4F_decompress(ctx, out.data() + out_pos, &dst, p + in_pos, &src, nullptr);
    if (LZ4F_isError(hint)) {
      LZ4F_freeDecompressionContext(ctx);
      throw Error(ErrorKind::Input, file, std::string("lz4 chunk does not decompress: ") + LZ4F_getErrorName(hint));
    }
    in_pos += src;
    out_pos += dst;
    if (src == 0 && dst == 0) break;  // no progress: output full or input exhausted
  }
  LZ4F_freeDecompressionContext(ctx);
  if (out_pos != out_size)
    throw Error(ErrorKind::Input, file, "lz4 chunk decompresses to " + std::to_string(out_pos) + " bytes, the chunk states " + std::to_string(out_size));
  return out;
}

Bytes bz2_decompress(const std::uint8_t* p, std::size_t n, std::size_t out_size, const std::string& file) {
  check_out_size(out_size, file);
  Bytes out(out_size + 1);  // one spare byte: a stream longer than stated is caught, not truncated
  unsigned int dst = static_cast<unsigned int>(out.size());
  const int r = BZ2_bzBuffToBuffDecompress(reinterpret_cast<char*>(out.data()), &dst,
                                           const_cast<char*>(reinterpret_cast<const char*>(p)), static_cast<unsigned int>(n), 0, 0);
  if (r != BZ_OK) throw Error(ErrorKind::Input, file, "bz2 chunk does not decompress (libbz2 error " + std::to_string(r) + ")");
  if (dst != out_size)
    throw Error(ErrorKind::Input, file, "bz2 chunk decompresses to " + std::to_string(dst) + " bytes, the chunk states " + std::to_string(out_size));
  out.resize(out_size);
  return out;
}

std::uint32_t crc32_of(const std::uint8_t* p, std::size_t n, std::uint32_t crc) {
  // zlib takes uInt lengths: feed it in pieces.
  while (n > 0) {
    const uInt piece = static_cast<uInt>(std::min<std::size_t>(n, 1u << 30));
    crc = static_cast<std::uint32_t>(::crc32(crc, p, piece));
    p += piece;
    n -= piece;
  }
  return crc;
}

}  // namespace frontier_seg::bag

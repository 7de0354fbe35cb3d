#include "io/atomic_file.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "frontier_seg/error.hpp"
#include "io/image_codec.hpp"

namespace fs = std::filesystem;

namespace frontier_seg {

static std::string temp_name(const std::string& path) {
  static std::atomic<unsigned> counter{0};
  return path + ".tmp." + std::to_string(::getpid()) + "." + std::to_string(counter++);
}

AtomicFileWriter::AtomicFileWriter(const std::string& path) : path_(path), tmp_(temp_name(path)) {
  fd_ = ::open(tmp_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) throw Error(ErrorKind::Output, path_, std::string("cannot create: ") + std::strerror(errno));
}

AtomicFileWriter::~AtomicFileWriter() {
  if (fd_ >= 0) {
    ::close(fd_);
    ::unlink(tmp_.c_str());
  }
}

void AtomicFileWriter::fail(const std::string& what) {
  const int e = errno;
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  ::unlink(tmp_.c_str());
  throw Error(ErrorKind::Output, path_, what + ": " + std::strerror(e));
}

void AtomicFileWriter::write(const void* bytes, std::size_t size) {
  if (fd_ < 0) throw Error(ErrorKind::Output, path_, "written after it was committed or failed");
  const char* p = static_cast<const char*>(bytes);
  while (size > 0) {
    const ssize_t n = ::write(fd_, p, size);
    if (n < 0) {
      if (errno == EINTR) continue;
      fail("write failed");
    }
    p += n;
    size -= static_cast<std::size_t>(n);
  }
}

void AtomicFileWriter::commit() {
  if (fd_ < 0) throw Error(ErrorKind::Output, path_, "committed twice or after a failure");
  if (::close(fd_) != 0) {
    fd_ = -1;
    fail("write failed");
  }
  fd_ = -1;
  if (::rename(tmp_.c_str(), path_.c_str()) != 0) {
    const int e = errno;
    ::unlink(tmp_.c_str());
    throw Error(ErrorKind::Output, path_, std::string("cannot rename into place: ") + std::strerror(e));
  }
}

void write_file_atomic(const std::string& path, const void* bytes, std::size_t size) {
  AtomicFileWriter w(path);
  w.write(bytes, size);
  w.commit();
}

void write_text_atomic(const std::string& path, const std::string& text) {
  write_file_atomic(path, text.data(), text.size());
}

void write_image_atomic(const std::string& path, const cv::Mat& image, const std::vector<int>& encode_params) {
  std::string ext = fs::path(path).extension().string();
  std::vector<std::uint8_t> buf;
  bool ok = false;
  try {
    ok = encode_image(ext, image, buf, encode_params);
  } catch (const cv::Exception& e) {
    throw Error(ErrorKind::Output, path, std::string("cannot encode image: ") + e.what());
  }
  if (!ok) throw Error(ErrorKind::Output, path, "cannot encode image as " + ext);
  write_file_atomic(path, buf.data(), buf.size());
}

std::string read_file(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw Error(ErrorKind::Input, path, "file does not exist");
  if (fs::is_directory(path, ec)) throw Error(ErrorKind::Input, path, "expected a file, got a folder");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(ErrorKind::Input, path, "cannot open for reading");
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) throw Error(ErrorKind::Input, path, "read failed");
  return ss.str();
}

void ensure_writable_dir(const std::string& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw Error(ErrorKind::Output, dir, "cannot create output folder: " + ec.message());
  if (!fs::is_directory(dir, ec)) throw Error(ErrorKind::Output, dir, "is not a folder");
  if (::access(dir.c_str(), W_OK | X_OK) != 0)
    throw Error(ErrorKind::Output, dir, "output folder is not writable");
}

}  // namespace frontier_seg

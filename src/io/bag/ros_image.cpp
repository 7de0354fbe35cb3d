#include "io/bag/ros_image.hpp"

#include <cstring>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "io/image_codec.hpp"

namespace frontier_seg::bag {

ImageKind image_kind(const std::string& type) {
  if (type == "sensor_msgs/Image" || type == "sensor_msgs/msg/Image") return ImageKind::Raw;
  if (type == "sensor_msgs/CompressedImage" || type == "sensor_msgs/msg/CompressedImage") return ImageKind::Compressed;
  return ImageKind::None;
}

namespace {

// Image messages larger than this are corrupt headers (a 16k × 16k RGBA frame is 1 GiB).
constexpr std::uint32_t kMaxSide = 1 << 15;

void finish(ImageMsg& m, Cursor& c) {
  const std::uint32_t len = c.u32();
  m.size = len;
  m.data = c.take(len);
}

// Compressed frames are decoded into width x height pixels the stream's header states, whatever
// the message's length: a corrupt header could make the decoder allocate gigabytes (fuzzing found
// a 2.2 GB one). 2^27 pixels (134 Mpx, 400 MB as BGR) is beyond any robot camera.
constexpr std::uint64_t kMaxPixels = std::uint64_t(1) << 27;

std::uint32_t be16(const std::uint8_t* p) { return (std::uint32_t(p[0]) << 8) | p[1]; }
std::uint32_t be32(const std::uint8_t* p) { return (be16(p) << 16) | be16(p + 2); }

// Width and height a JPEG (its frame header, before the first scan) or PNG (IHDR) stream states;
// false when it states none.
bool compressed_dims(const std::uint8_t* d, std::size_t n, std::uint32_t& w, std::uint32_t& h) {
  static const std::uint8_t png[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (n >= 24 && std::memcmp(d, png, 8) == 0 && std::memcmp(d + 12, "IHDR", 4) == 0) {
    w = be32(d + 16);
    h = be32(d + 20);
    return true;
  }
  if (n < 4 || d[0] != 0xFF || d[1] != 0xD8) return false;
  std::size_t i = 2;
  while (i + 4 <= n) {
    if (d[i] != 0xFF) return false;
    const std::uint8_t mk = d[i + 1];
    if (mk == 0xFF) {  // fill byte
      ++i;
      continue;
    }
    if (mk == 0x01 || (mk >= 0xD0 && mk <= 0xD8)) {  // markers without a length
      i += 2;
      continue;
    }
    if (mk == 0xDA || mk == 0xD9) return false;  // a scan or the end before any frame header
    const std::uint32_t len = be16(d + i + 2);
    const bool sof = mk >= 0xC0 && mk <= 0xCF && mk != 0xC4 && mk != 0xC8 && mk != 0xCC;
    if (sof) {
      if (len < 7 || i + 9 > n) return false;
      h = be16(d + i + 5);
      w = be16(d + i + 7);
      return true;
    }
    if (len < 2) return false;
    i += 2 + len;
  }
  return false;
}

bool plausible(std::uint32_t w, std::uint32_t h) {
  return w > 0 && h > 0 && w <= kMaxSide && h <= kMaxSide && std::uint64_t(w) * h <= kMaxPixels;
}

// Decodes a JPEG or PNG frame into BGR after checking the size its header states.
cv::Mat decode_compressed(const ImageMsg& m, const std::string& what) {
  std::uint32_t w = 0, h = 0;
  if (!compressed_dims(m.data, m.size, w, h))
    throw Error(ErrorKind::Input, what, "compressed image (" + m.encoding + ") has no JPEG or PNG header");
  if (!plausible(w, h))
    throw Error(ErrorKind::Input, what, "compressed image states an implausible size " + std::to_string(w) + "x" + std::to_string(h));
  cv::Mat img;
  try {
    img = decode_image(m.data, m.size, ImageRead::color);
  } catch (const cv::Exception&) {
    img.release();
  }
  return img;
}

}  // namespace

ImageMsg decode_ros1(ImageKind kind, const std::uint8_t* p, std::size_t n, const std::string& what) {
  Cursor c(p, n, what);
  ImageMsg m;
  m.kind = kind;
  c.u32();  // seq
  const std::uint32_t sec = c.u32(), nsec = c.u32();
  m.stamp_ns = static_cast<std::int64_t>(sec) * 1000000000 + nsec;
  m.frame_id = c.str(c.u32());
  if (kind == ImageKind::Raw) {
    m.height = c.u32();
    m.width = c.u32();
    m.encoding = c.str(c.u32());
    m.big_endian = c.u8() != 0;
    m.step = c.u32();
  } else {
    m.encoding = c.str(c.u32());
  }
  finish(m, c);
  return m;
}

ImageMsg decode_cdr(ImageKind kind, const std::uint8_t* p, std::size_t n, const std::string& what) {
  if (n < 4) throw Error(ErrorKind::Input, what, "CDR message shorter than its 4-byte encapsulation header");
  // Encapsulation: 0x00 0x00 CDR big-endian, 0x00 0x01 CDR little-endian (what rclcpp writes).
  if (p[0] != 0 || p[1] > 1)
    throw Error(ErrorKind::Input, what, "unsupported CDR encapsulation 0x" + std::to_string(p[0]) + "/" + std::to_string(p[1]) +
                                            " (expected plain CDR, 0x00 0x00 or 0x00 0x01)");
  Cursor c(p, n, what, p[1] == 0);
  c.seek(4);
  const std::size_t origin = 4;
  auto u32 = [&] {
    c.align(4, origin);
    return c.u32();
  };
  auto str = [&] {
    const std::uint32_t len = u32();
    std::string s = c.str(len);
    if (!s.empty() && s.back() == '\0') s.pop_back();  // CDR strings count their NUL
    return s;
  };
  ImageMsg m;
  m.kind = kind;
  const std::int32_t sec = static_cast<std::int32_t>(u32());
  const std::uint32_t nsec = u32();
  m.stamp_ns = static_cast<std::int64_t>(sec) * 1000000000 + nsec;
  m.frame_id = str();
  if (kind == ImageKind::Raw) {
    m.height = u32();
    m.width = u32();
    m.encoding = str();
    m.big_endian = c.u8() != 0;
    m.step = u32();
  } else {
    m.encoding = str();
  }
  const std::uint32_t len = u32();
  m.size = len;
  m.data = c.take(len);
  return m;
}

namespace {

struct EncodingInfo {
  int channels, bytes, to_bgr;  // to_bgr: the OpenCV conversion (demosaicing, YUV), -1 if none
};

bool encoding_info(const std::string& e, EncodingInfo& out) {
  // cv_bridge's mapping: OpenCV names a Bayer pattern by its second row, so ROS rggb is BayerBG;
  // ROS's yuv422 is UYVY byte order, yuv422_yuy2 YUYV (ROS 2 also names them uyvy / yuyv), two
  // bytes a pixel, BT.601 as OpenCV converts it.
  static const std::pair<const char*, EncodingInfo> table[] = {
      {"rgb8", {3, 1, -1}}, {"bgr8", {3, 1, -1}}, {"rgba8", {4, 1, -1}}, {"bgra8", {4, 1, -1}},
      {"mono8", {1, 1, -1}}, {"8UC1", {1, 1, -1}}, {"mono16", {1, 2, -1}}, {"16UC1", {1, 2, -1}},
      {"bayer_rggb8", {1, 1, cv::COLOR_BayerBG2BGR}}, {"bayer_bggr8", {1, 1, cv::COLOR_BayerRG2BGR}},
      {"bayer_gbrg8", {1, 1, cv::COLOR_BayerGR2BGR}}, {"bayer_grbg8", {1, 1, cv::COLOR_BayerGB2BGR}},
      {"yuv422", {2, 1, cv::COLOR_YUV2BGR_UYVY}}, {"uyvy", {2, 1, cv::COLOR_YUV2BGR_UYVY}},
      {"yuv422_yuy2", {2, 1, cv::COLOR_YUV2BGR_YUYV}}, {"yuyv", {2, 1, cv::COLOR_YUV2BGR_YUYV}},
  };
  for (const auto& t : table)
    if (e == t.first) {
      out = t.second;
      return true;
    }
  return false;
}

}  // namespace

bool known_encoding(const std::string& encoding) {
  EncodingInfo i{};
  return encoding_info(encoding, i);
}

cv::Mat to_bgr(const ImageMsg& m, const std::string& what) {
  if (m.kind == ImageKind::Compressed) {
    std::string f = m.encoding;
    for (char& ch : f) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
    if (f.find("jpeg") == std::string::npos && f.find("jpg") == std::string::npos && f.find("png") == std::string::npos)
      throw Error(ErrorKind::Input, what, "unsupported CompressedImage format '" + m.encoding + "' (expected jpeg or png)");
    const cv::Mat bgr = decode_compressed(m, what);
    if (bgr.empty()) throw Error(ErrorKind::Input, what, "compressed image (" + m.encoding + ") does not decode");
    return bgr;
  }
  EncodingInfo info{};
  if (!encoding_info(m.encoding, info))
    throw Error(ErrorKind::Input, what, "unknown image encoding '" + m.encoding +
                                            "' (supported: rgb8 bgr8 rgba8 bgra8 mono8 mono16 bayer_rggb8 bayer_bggr8 bayer_gbrg8 bayer_grbg8 yuv422 (uyvy) yuv422_yuy2 (yuyv))");
  if (m.width == 0 || m.height == 0 || m.width > kMaxSide || m.height > kMaxSide)
    throw Error(ErrorKind::Input, what, "image size " + std::to_string(m.width) + "x" + std::to_string(m.height) + " is empty or implausible");
  if (info.channels == 2 && m.width % 2 != 0)
    throw Error(ErrorKind::Input, what, "image width " + std::to_string(m.width) + " is odd: " + m.encoding + " carries two pixels in four bytes");
  const std::uint64_t row = std::uint64_t(m.width) * info.channels * info.bytes;
  if (m.step < row)
    throw Error(ErrorKind::Input, what, "image step " + std::to_string(m.step) + " is smaller than width " + std::to_string(m.width) +
                                            " x " + std::to_string(info.channels * info.bytes) + " bytes per pixel (" + m.encoding + ")");
  if (m.size < std::uint64_t(m.step) * m.height)
    throw Error(ErrorKind::Input, what, "image data is " + std::to_string(m.size) + " bytes, shorter than step " + std::to_string(m.step) +
                                            " x height " + std::to_string(m.height));
  const int h = static_cast<int>(m.height), w = static_cast<int>(m.width);
  const int type = CV_MAKETYPE(info.bytes == 2 ? CV_16U : CV_8U, info.channels);
  // Rows of 16-bit pixels at an odd step (padding bytes): repacked, as cv::Mat needs whole pixels.
  std::vector<std::uint8_t> packed;
  const std::uint8_t* base = m.data;
  std::size_t step = m.step;
  if (step % static_cast<std::size_t>(info.bytes) != 0) {
    packed.resize(static_cast<std::size_t>(row) * m.height);
    for (std::uint32_t y = 0; y < m.height; ++y) std::memcpy(packed.data() + y * row, m.data + std::size_t(y) * m.step, row);
    base = packed.data();
    step = row;
  }
  const cv::Mat src(h, w, type, const_cast<std::uint8_t*>(base), step);
  cv::Mat bgr;
  const std::string& e = m.encoding;
  if (info.to_bgr >= 0) cv::cvtColor(src, bgr, info.to_bgr);
  else if (e == "rgb8") cv::cvtColor(src, bgr, cv::COLOR_RGB2BGR);
  else if (e == "bgr8") bgr = src.clone();
  else if (e == "rgba8") cv::cvtColor(src, bgr, cv::COLOR_RGBA2BGR);
  else if (e == "bgra8") cv::cvtColor(src, bgr, cv::COLOR_BGRA2BGR);
  else if (info.bytes == 1) cv::cvtColor(src, bgr, cv::COLOR_GRAY2BGR);
  else {
    // 16-bit mono: byte order as the message says, then the high byte (a fixed scale, so the
    // brightness of a frame does not depend on its neighbours or its own range).
    cv::Mat v = src.clone();
    const bool host_big = false;
    if (m.big_endian != host_big)
      for (int y = 0; y < h; ++y) {
        auto* r = v.ptr<std::uint16_t>(y);
        for (int x = 0; x < w; ++x) r[x] = static_cast<std::uint16_t>((r[x] >> 8) | (r[x] << 8));
      }
    cv::Mat g8;
    v.convertTo(g8, CV_8U, 1.0 / 256.0);
    cv::cvtColor(g8, bgr, cv::COLOR_GRAY2BGR);
  }
  return bgr;
}

cv::Size image_size(const ImageMsg& m) {
  if (m.kind == ImageKind::Raw) return {static_cast<int>(m.width), static_cast<int>(m.height)};
  std::uint32_t w = 0, h = 0;
  if (!compressed_dims(m.data, m.size, w, h) || !plausible(w, h)) return {};
  return {static_cast<int>(w), static_cast<int>(h)};
}

namespace {

class CdrWriter {
 public:
  CdrWriter() { b_ = {0x00, 0x01, 0x00, 0x00}; }
  void u32(std::uint32_t v) {
    pad(4);
    raw(&v, 4);
  }
  void u8(std::uint8_t v) { b_.push_back(v); }
  void str(const std::string& s) {
    u32(static_cast<std::uint32_t>(s.size() + 1));
    raw(s.data(), s.size());
    b_.push_back(0);
  }
  void bytes(const std::uint8_t* p, std::size_t n) {
    u32(static_cast<std::uint32_t>(n));
    raw(p, n);
  }
  void header(std::int64_t stamp_ns, const std::string& frame_id) {
    std::int64_t sec = stamp_ns / 1000000000, ns = stamp_ns % 1000000000;
    if (ns < 0) ns += 1000000000, --sec;
    u32(static_cast<std::uint32_t>(static_cast<std::int32_t>(sec)));
    u32(static_cast<std::uint32_t>(ns));
    str(frame_id);
  }
  Bytes take() { return std::move(b_); }

 private:
  void pad(std::size_t a) {
    while ((b_.size() - 4) % a) b_.push_back(0);
  }
  void raw(const void* p, std::size_t n) {
    const auto* q = static_cast<const std::uint8_t*>(p);
    b_.insert(b_.end(), q, q + n);
  }
  Bytes b_;
};

}  // namespace

Bytes encode_cdr_image(std::int64_t stamp_ns, const std::string& frame_id, std::uint32_t height, std::uint32_t width,
                       const std::string& encoding, std::uint32_t step, const std::uint8_t* data, std::size_t size) {
  CdrWriter w;
  w.header(stamp_ns, frame_id);
  w.u32(height);
  w.u32(width);
  w.str(encoding);
  w.u8(0);  // little-endian pixels
  w.u32(step);
  w.bytes(data, size);
  return w.take();
}

Bytes encode_cdr_compressed(std::int64_t stamp_ns, const std::string& frame_id, const std::string& format,
                            const std::uint8_t* data, std::size_t size) {
  CdrWriter w;
  w.header(stamp_ns, frame_id);
  w.str(format);
  w.bytes(data, size);
  return w.take();
}

static const char* kSep = "================================================================================\n";

const std::string& ros2msg_image_schema() {
  static const std::string s = std::string(
                                   "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\n"
                                   "uint32 step\nuint8[] data\n") +
                               kSep + "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n" + kSep +
                               "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";
  return s;
}

const std::string& ros2msg_compressed_schema() {
  static const std::string s = std::string("std_msgs/Header header\nstring format\nuint8[] data\n") + kSep +
                               "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n" + kSep +
                               "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";
  return s;
}

}  // namespace frontier_seg::bag

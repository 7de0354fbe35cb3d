#include "temporal/window.hpp"

#include <cstring>

#include "frontier_seg/error.hpp"

namespace frontier_seg {

namespace {

constexpr char kMagic[8] = {'F', 'S', 'W', 'I', 'N', 'D', '0', '1'};
constexpr char kFrameMagic[8] = {'F', 'S', 'F', 'R', 'A', 'M', '0', '1'};

// Two passes over the same calls: the first only counts the bytes, the second writes them into a
// string reserved to that size. Appending into a growing string copied a window's descriptors
// into fresh pages on every regrowth and once more on return, for every window: ~5 000 of the
// 48 000 page faults of a 40-frame MobileNetV2 run (a fault costs microseconds on a VM).
class Writer {
 public:
  explicit Writer(bool counting) : counting_(counting) {}
  void bytes(const void* p, std::size_t n) {
    if (counting_) size += n;
    else out.append(static_cast<const char*>(p), n);
  }
  template <class T>
  void pod(T v) { bytes(&v, sizeof v); }
  void str(const std::string& s) {
    pod<std::uint64_t>(s.size());
    bytes(s.data(), s.size());
  }
  template <class T>
  void vec(const std::vector<T>& v) {
    pod<std::uint64_t>(v.size());
    bytes(v.data(), v.size() * sizeof(T));
  }
  std::size_t size = 0;
  std::string out;

 private:
  bool counting_;
};

template <class Put>
std::string written(const Put& put) {
  Writer count(true);
  put(count);
  Writer o(false);
  o.out.reserve(count.size);
  put(o);
  return std::move(o.out);
}

class Reader {
 public:
  Reader(const std::string& b, const std::string& p, const char* magic) : bytes(b), path(p) {
    need(8);
    if (std::memcmp(bytes.data(), magic, 8) != 0) fail("bad magic");
    pos = 8;
  }
  template <class T>
  T pod() {
    need(sizeof(T));
    T v;
    std::memcpy(&v, bytes.data() + pos, sizeof v);
    pos += sizeof v;
    return v;
  }
  std::string str() {
    const auto n = pod<std::uint64_t>();
    need(n);
    std::string s = bytes.substr(pos, n);
    pos += n;
    return s;
  }
  template <class T>
  std::vector<T> vec() {
    const auto n = pod<std::uint64_t>();
    if (n > (bytes.size() - pos) / sizeof(T)) fail("array length past the end");
    std::vector<T> v(n);
    if (n) std::memcpy(v.data(), bytes.data() + pos, n * sizeof(T));
    pos += n * sizeof(T);
    return v;
  }
  void need(std::size_t n) {
    if (n > bytes.size() - pos) fail("truncated");
  }
  [[noreturn]] void fail(const std::string& why) {
    throw Error(ErrorKind::Input, path, "corrupt cache file (" + why + "); delete it to recompute");
  }
  const std::string& bytes;
  const std::string& path;
  std::size_t pos = 0;
};

// A frame's identity and superpixel sizes, as both files store them.
void put_record(Writer& o, const FrameRecord& f) {
  o.pod<std::uint64_t>(f.index);
  o.str(f.input);
  o.str(f.name);
  o.pod<std::int32_t>(f.width);
  o.pod<std::int32_t>(f.height);
  o.vec(f.sp_pixels);
}
void get_record(Reader& r, FrameRecord& f) {
  f.index = r.pod<std::uint64_t>();
  f.input = r.str();
  f.name = r.str();
  f.width = r.pod<std::int32_t>();
  f.height = r.pod<std::int32_t>();
  f.sp_pixels = r.vec<std::uint32_t>();
}

}  // namespace

std::string serialize(const WindowResult& w) {
  return written([&](Writer& o) {
    o.bytes(kMagic, 8);
    o.pod<std::int32_t>(w.window);
    o.pod<std::int32_t>(w.dim);
    o.pod<std::int32_t>(w.local_k);
    o.pod<std::uint64_t>(w.frames.size());
    for (const auto& f : w.frames) {
      put_record(o, f);
      o.vec(f.sp_segment);
      o.pod<std::int32_t>(f.n_segments);
    }
    o.vec(w.descriptors);
    o.vec(w.seg_pixels);
    o.vec(w.seg_label);
  });
}

WindowResult deserialize_window(const std::string& bytes, const std::string& path) {
  Reader r(bytes, path, kMagic);
  WindowResult w;
  w.window = r.pod<std::int32_t>();
  w.dim = r.pod<std::int32_t>();
  w.local_k = r.pod<std::int32_t>();
  const auto nf = r.pod<std::uint64_t>();
  if (nf > bytes.size()) r.fail("frame count");
  std::size_t total = 0;
  for (std::uint64_t i = 0; i < nf; ++i) {
    FrameRecord f;
    get_record(r, f);
    f.sp_segment = r.vec<std::int32_t>();
    f.n_segments = r.pod<std::int32_t>();
    if (f.sp_pixels.size() != f.sp_segment.size() || f.n_segments < 0) r.fail("frame record");
    for (auto s : f.sp_segment)
      if (s < 0 || s >= f.n_segments) r.fail("segment index");
    total += static_cast<std::size_t>(f.n_segments);
    w.frames.push_back(std::move(f));
  }
  w.descriptors = r.vec<float>();
  w.seg_pixels = r.vec<std::uint32_t>();
  w.seg_label = r.vec<std::int32_t>();
  if (w.dim <= 0 || w.seg_pixels.size() != total || w.descriptors.size() != total * static_cast<std::size_t>(w.dim) ||
      (!w.seg_label.empty() && w.seg_label.size() != total) || r.pos != bytes.size())
    r.fail("sizes do not agree");
  return w;
}

std::string serialize(const FrameFeatures& f) {
  return written([&](Writer& o) {
    o.bytes(kFrameMagic, 8);
    put_record(o, f.rec);
    o.pod<std::int32_t>(f.dim);
    o.vec(f.pooled);
    o.vec(f.cls);
    o.vec(f.registers);
  });
}

FrameFeatures deserialize_frame(const std::string& bytes, const std::string& path) {
  Reader r(bytes, path, kFrameMagic);
  FrameFeatures f;
  get_record(r, f.rec);
  f.dim = r.pod<std::int32_t>();
  f.pooled = r.vec<float>();
  f.cls = r.vec<float>();
  f.registers = r.vec<float>();
  const std::size_t d = f.dim > 0 ? static_cast<std::size_t>(f.dim) : 0;
  if (d == 0 || f.rec.sp_pixels.empty() || f.pooled.size() != f.rec.sp_pixels.size() * d ||
      (!f.cls.empty() && f.cls.size() != d) || f.registers.size() % d != 0 || r.pos != bytes.size())
    r.fail("sizes do not agree");
  return f;
}

}  // namespace frontier_seg

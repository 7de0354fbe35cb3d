#include "backbones/safetensors.hpp"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <nlohmann/json.hpp>

#include "frontier_seg/error.hpp"

namespace frontier_seg {

namespace {

std::size_t dtype_size(const std::string& d) {
  if (d == "F32" || d == "I32" || d == "U32") return 4;
  if (d == "F16" || d == "BF16" || d == "I16" || d == "U16") return 2;
  if (d == "F64" || d == "I64" || d == "U64") return 8;
  if (d == "I8" || d == "U8" || d == "BOOL" || d == "F8_E4M3" || d == "F8_E5M2") return 1;
  return 0;
}

}  // namespace

std::string shape_str(const std::vector<std::int64_t>& s) {
  std::string o = "[";
  for (std::size_t i = 0; i < s.size(); ++i) o += (i ? ", " : "") + std::to_string(s[i]);
  return o + "]";
}

float half_to_float(std::uint16_t h) {
  const std::uint32_t sign = static_cast<std::uint32_t>(h & 0x8000u) << 16;
  std::uint32_t exp = (h >> 10) & 0x1f, man = h & 0x3ffu, bits;
  if (exp == 0) {
    if (man == 0) {
      bits = sign;
    } else {  // subnormal: renormalise
      exp = 127 - 15 + 1;
      while ((man & 0x400u) == 0) {
        man <<= 1;
        --exp;
      }
      man &= 0x3ffu;
      bits = sign | (exp << 23) | (man << 13);
    }
  } else if (exp == 31) {
    bits = sign | 0x7f800000u | (man << 13);
  } else {
    bits = sign | ((exp + 127 - 15) << 23) | (man << 13);
  }
  float f;
  std::memcpy(&f, &bits, 4);
  return f;
}

SafeTensors::SafeTensors(const std::string& path) : path_(path) {
  int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw Error(ErrorKind::Weights, path, std::string("cannot open weights: ") + std::strerror(errno));
  struct stat st{};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    throw Error(ErrorKind::Weights, path, "weights path is not a regular file");
  }
  size_ = static_cast<std::size_t>(st.st_size);
  if (size_ < 8) {
    ::close(fd);
    throw Error(ErrorKind::Weights, path, "truncated safetensors file: " + std::to_string(size_) + " bytes, need at least 8");
  }
  void* p = ::mmap(nullptr, size_, PROT_READ, MAP_PRIVATE, fd, 0);
  ::close(fd);
  if (p == MAP_FAILED) throw Error(ErrorKind::Weights, path, std::string("cannot map weights: ") + std::strerror(errno));
  base_ = static_cast<const std::uint8_t*>(p);
  mapped_ = true;
  try {
    parse();
  } catch (...) {
    ::munmap(const_cast<std::uint8_t*>(base_), size_);
    mapped_ = false;
    throw;
  }
}

SafeTensors::SafeTensors(const std::uint8_t* bytes, std::size_t size, const std::string& name)
    : path_(name), base_(bytes), size_(size) {
  parse();
}

SafeTensors::~SafeTensors() {
  if (mapped_) ::munmap(const_cast<std::uint8_t*>(base_), size_);
}

void SafeTensors::parse() {
  auto bad = [&](const std::string& why) { return Error(ErrorKind::Weights, path_, "invalid safetensors file: " + why); };
  if (size_ < 8) throw bad("truncated (" + std::to_string(size_) + " bytes)");
  std::uint64_t n = 0;
  for (int i = 0; i < 8; ++i) n |= static_cast<std::uint64_t>(base_[i]) << (8 * i);
  if (n > size_ - 8) throw bad("header length " + std::to_string(n) + " runs past the end of the " + std::to_string(size_) + "-byte file");
  if (n == 0) throw bad("empty header");
  data_off_ = 8 + static_cast<std::size_t>(n);
  const std::size_t data_size = size_ - data_off_;
  nlohmann::json h = nlohmann::json::parse(base_ + 8, base_ + 8 + n, nullptr, false);
  if (h.is_discarded()) throw bad("header is not valid JSON");
  if (!h.is_object()) throw bad("header is not a JSON object");
  std::vector<std::pair<std::size_t, std::size_t>> ranges;
  for (auto it = h.begin(); it != h.end(); ++it) {
    const std::string& name = it.key();
    const auto& v = it.value();
    if (name == "__metadata__") {
      if (!v.is_object()) throw bad("__metadata__ is not an object");
      for (auto m = v.begin(); m != v.end(); ++m)
        if (m.value().is_string()) metadata_[m.key()] = m.value().get<std::string>();
      continue;
    }
    if (!v.is_object() || !v.contains("dtype") || !v.contains("shape") || !v.contains("data_offsets") ||
        !v["dtype"].is_string() || !v["shape"].is_array() || !v["data_offsets"].is_array() || v["data_offsets"].size() != 2)
      throw bad("tensor '" + name + "' lacks dtype/shape/data_offsets");
    TensorInfo t;
    t.dtype = v["dtype"].get<std::string>();
    const std::size_t es = dtype_size(t.dtype);
    if (es == 0) throw bad("tensor '" + name + "' has unsupported dtype " + t.dtype);
    std::uint64_t count = 1;
    for (const auto& d : v["shape"]) {
      if (!d.is_number_unsigned()) throw bad("tensor '" + name + "' has a non-integer or negative dimension");
      const std::uint64_t x = d.get<std::uint64_t>();
      if (x != 0 && count > (std::uint64_t(1) << 48) / x) throw bad("tensor '" + name + "' is impossibly large");
      count *= x;
      t.shape.push_back(static_cast<std::int64_t>(x));
    }
    const auto& o = v["data_offsets"];
    if (!o[0].is_number_unsigned() || !o[1].is_number_unsigned()) throw bad("tensor '" + name + "' has bad data_offsets");
    const std::uint64_t b = o[0].get<std::uint64_t>(), e = o[1].get<std::uint64_t>();
    if (b > e || e > data_size)
      throw bad("tensor '" + name + "' offsets [" + std::to_string(b) + ", " + std::to_string(e) + ") lie outside the " +
                std::to_string(data_size) + "-byte data area");
    if (e - b != count * es)
      throw bad("tensor '" + name + "' holds " + std::to_string(e - b) + " bytes but " + t.dtype + " " + shape_str(t.shape) +
                " needs " + std::to_string(count * es));
    t.begin = static_cast<std::size_t>(b);
    t.end = static_cast<std::size_t>(e);
    if (e > b) ranges.emplace_back(t.begin, t.end);
    tensors_.emplace(name, std::move(t));
  }
  std::sort(ranges.begin(), ranges.end());
  for (std::size_t i = 1; i < ranges.size(); ++i)
    if (ranges[i].first < ranges[i - 1].second) throw bad("tensor data ranges overlap");
}

std::vector<float> SafeTensors::load_any(const std::string& name, std::vector<std::int64_t>& shape) const {
  auto it = tensors_.find(name);
  if (it == tensors_.end()) throw Error(ErrorKind::Weights, path_, "missing tensor '" + name + "'");
  const TensorInfo& t = it->second;
  shape = t.shape;
  const std::uint8_t* p = base_ + data_off_ + t.begin;
  const std::size_t bytes = t.end - t.begin;
  std::vector<float> out;
  if (t.dtype == "F32") {
    out.resize(bytes / 4);
    std::memcpy(out.data(), p, bytes);
  } else if (t.dtype == "F16" || t.dtype == "BF16") {
    out.resize(bytes / 2);
    const bool bf = t.dtype == "BF16";
    for (std::size_t i = 0; i < out.size(); ++i) {
      std::uint16_t h;
      std::memcpy(&h, p + 2 * i, 2);
      if (bf) {
        const std::uint32_t bits = static_cast<std::uint32_t>(h) << 16;
        std::memcpy(&out[i], &bits, 4);
      } else {
        out[i] = half_to_float(h);
      }
    }
  } else {
    throw Error(ErrorKind::Weights, path_, "tensor '" + name + "' has dtype " + t.dtype + ", expected F32, F16 or BF16");
  }
  return out;
}

std::vector<float> SafeTensors::load(const std::string& name, const std::vector<std::int64_t>& expected) const {
  auto it = tensors_.find(name);
  if (it == tensors_.end()) throw Error(ErrorKind::Weights, path_, "missing tensor '" + name + "' (expected shape " + shape_str(expected) + ")");
  if (it->second.shape != expected)
    throw Error(ErrorKind::Weights, path_, "tensor '" + name + "' has shape " + shape_str(it->second.shape) + ", expected " + shape_str(expected));
  std::vector<std::int64_t> s;
  return load_any(name, s);
}

WeightLoader::WeightLoader(const SafeTensors& st, const std::string& optional_prefix) : st_(st) {
  // The prefix is in use when every tensor carries it (as in some exported checkpoints).
  bool all = !st.tensors().empty();
  for (const auto& kv : st.tensors()) all = all && kv.first.rfind(optional_prefix, 0) == 0;
  if (all) prefix_ = optional_prefix;
}

bool WeightLoader::has(const std::string& name) const { return st_.has(prefix_ + name); }

std::vector<std::int64_t> WeightLoader::shape_of(const std::string& name) const {
  auto it = st_.tensors().find(prefix_ + name);
  if (it == st_.tensors().end()) throw Error(ErrorKind::Weights, st_.path(), "missing tensor '" + prefix_ + name + "'");
  return it->second.shape;
}

std::vector<float> WeightLoader::get(const std::string& name, const std::vector<std::int64_t>& shape) {
  used_.insert(prefix_ + name);
  return st_.load(prefix_ + name, shape);
}

void WeightLoader::check_all_used(const std::string& architecture) const {
  std::vector<std::string> extra;
  for (const auto& kv : st_.tensors())
    if (!used_.count(kv.first)) extra.push_back(kv.first);
  if (extra.empty()) return;
  std::string list;
  for (std::size_t i = 0; i < extra.size() && i < 6; ++i) list += (i ? ", " : "") + extra[i];
  if (extra.size() > 6) list += ", ... (" + std::to_string(extra.size()) + " in all)";
  throw Error(ErrorKind::Weights, st_.path(), "unknown tensors for " + architecture + ": " + list + " (not a checkpoint of this architecture?)");
}

}  // namespace frontier_seg

#pragma once
// safetensors reader: memory-mapped, every header entry validated before any tensor is touched,
// F32/F16/BF16 converted to float32 once at load. Strict loading on top: a model asks for each
// tensor by name with the shape it expects and gets a got/expected error otherwise.
#include <cstdint>
#include <map>
#include <set>
#include <string>
#include <vector>

namespace frontier_seg {

struct TensorInfo {
  std::string dtype;                 ///< "F32", "F16", "BF16", "I64", ...
  std::vector<std::int64_t> shape;
  std::size_t begin = 0, end = 0;    ///< byte offsets within the data area
};

class SafeTensors {
 public:
  /// Maps and validates `path`; throws Error(Weights) naming the file for any defect.
  explicit SafeTensors(const std::string& path);
  /// Validates an in-memory file (tests, fuzzing). `bytes` must outlive the object.
  SafeTensors(const std::uint8_t* bytes, std::size_t size, const std::string& name);
  ~SafeTensors();
  SafeTensors(const SafeTensors&) = delete;
  SafeTensors& operator=(const SafeTensors&) = delete;

  const std::string& path() const { return path_; }
  const std::map<std::string, TensorInfo>& tensors() const { return tensors_; }
  const std::map<std::string, std::string>& metadata() const { return metadata_; }
  bool has(const std::string& name) const { return tensors_.count(name) != 0; }
  /// The tensor as float32; throws Error(Weights) when missing, of another shape or a non-float dtype.
  std::vector<float> load(const std::string& name, const std::vector<std::int64_t>& expected_shape) const;
  /// The tensor as float32 whatever its shape (the shape is returned).
  std::vector<float> load_any(const std::string& name, std::vector<std::int64_t>& shape) const;

 private:
  void parse();
  std::string path_;
  const std::uint8_t* base_ = nullptr;
  std::size_t size_ = 0;
  std::size_t data_off_ = 0;
  bool mapped_ = false;
  std::map<std::string, TensorInfo> tensors_;
  std::map<std::string, std::string> metadata_;
};

/// Tracks which tensors a model consumed so leftovers can be refused loudly. Names are looked up
/// with an optional prefix (e.g. "dinov2.") that is detected once.
class WeightLoader {
 public:
  WeightLoader(const SafeTensors& st, const std::string& optional_prefix);
  std::vector<float> get(const std::string& name, const std::vector<std::int64_t>& shape);
  /// Shape of a tensor that must exist (throws a got/expected-style error otherwise).
  std::vector<std::int64_t> shape_of(const std::string& name) const;
  bool has(const std::string& name) const;
  void ignore(const std::string& name) { used_.insert(prefix_ + name); }
  /// Throws Error(Weights) listing tensors nobody asked for (other than those ignored).
  void check_all_used(const std::string& architecture) const;
  const SafeTensors& file() const { return st_; }

 private:
  const SafeTensors& st_;
  std::string prefix_;
  std::set<std::string> used_;
};

std::string shape_str(const std::vector<std::int64_t>& s);
float half_to_float(std::uint16_t h);

}  // namespace frontier_seg

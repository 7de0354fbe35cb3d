#include "io/run_json.hpp"

#include <filesystem>
#include <fstream>
#include <regex>

#include "frontier_seg/error.hpp"
#include "io/atomic_file.hpp"

namespace fs = std::filesystem;

namespace frontier_seg {

nlohmann::json params_to_json(const PipelineParams& p) {
  nlohmann::json j;
  j["preset"] = p.preset;
  j["size"] = p.superpixels.size;
  j["region_size"] = p.superpixels.region_size;
  j["blur_sigma"] = p.superpixels.blur_sigma;
  j["slic_iterations"] = p.superpixels.iterations;
  j["slic_algorithm"] = p.superpixels.fast_slico ? "SLICO (frontier-seg)" : "SLICO (OpenCV ximgproc)";
  j["min_element_percent"] = p.superpixels.min_element_percent;
  j["register_weight"] = p.descriptors.register_weight;
  j["cls_weight"] = p.descriptors.cls_weight;
  j["attention_temperature"] = p.descriptors.attention_temperature;
  j["l2_normalize"] = p.descriptors.l2_normalize;
  j["layer_weights"] = p.descriptors.layer_weights.empty() ? nlohmann::json("equal") : nlohmann::json(p.descriptors.layer_weights);
  j["window"] = p.window;
  j["k_local"] = p.k_local;
  j["k_global"] = p.k_global;
  j["per_frame"] = p.per_frame;
  j["n_init"] = p.n_init;
  j["global_restarts"] = p.global_restarts > 0 ? p.global_restarts : p.n_init;
  j["weight_by_pixels"] = p.weight_by_pixels;
  j["seeding_trials"] = p.seeding_trials;
  j["max_iter"] = p.max_iter;
  j["seed"] = p.seed;
  j["threads"] = p.threads;
  j["overlap_stages"] = p.overlap_stages;
  return j;
}

std::vector<RunFrame> parse_run_frames(const std::string& text, const std::string& outdir, const std::string& path) {
  nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object()) throw Error(ErrorKind::Input, path, "not a JSON object");
  auto it = j.find("frames");
  if (it == j.end() || !it->is_array()) throw Error(ErrorKind::Input, path, "no \"frames\" array");
  // The folder segment ran in: a relative frame input is relative to it, where the file is there (a
  // video frame's "#N" and a bag message's "#TOPIC#N" kept: the longest prefix that exists).
  fs::path cwd;
  if (auto c = j.find("cwd"); c != j.end() && c->is_string()) cwd = c->get<std::string>();
  auto resolve = [&](const std::string& input) {
    if (cwd.empty() || input.empty() || !fs::path(input).is_relative()) return input;
    for (std::size_t end = input.size(); end != std::string::npos && end > 0; end = input.rfind('#', end - 1)) {
      std::error_code ec;
      const fs::path there = cwd / input.substr(0, end);
      if (fs::exists(there, ec)) return there.lexically_normal().string() + input.substr(end);
    }
    return input;
  };
  std::vector<RunFrame> out;
  for (const auto& f : *it) {
    if (!f.is_object() || !f.contains("index") || !f.contains("input") || !f.contains("labels") ||
        !f["index"].is_number_unsigned() || !f["input"].is_string() || !f["labels"].is_string())
      throw Error(ErrorKind::Input, path, "frame entry " + std::to_string(out.size()) + " lacks index/input/labels");
    RunFrame r;
    r.index = f["index"].get<std::size_t>();
    r.input = resolve(f["input"].get<std::string>());
    r.labels = (fs::path(outdir) / f["labels"].get<std::string>()).string();
    out.push_back(std::move(r));
  }
  if (out.empty()) throw Error(ErrorKind::Input, path, "frame list is empty");
  return out;
}

void write_run_json_streaming(const std::string& path, nlohmann::json run, const std::string& frames_jsonl) {
  // The frames go where a placeholder string stands in run.dump(2): "frames" is one member of the
  // top-level object, so its elements sit at indent 4 and their members at 6.
  const std::string mark = "@frontier-seg frames@";
  run["frames"] = mark;
  const std::string text = run.dump(2) + "\n";
  const std::string quoted = "\"" + mark + "\"";
  const std::size_t at = text.find(quoted);
  if (at == std::string::npos) throw Error(ErrorKind::Output, path, "internal: no frames member to fill");
  std::ifstream in(frames_jsonl);
  if (!in) throw Error(ErrorKind::Input, frames_jsonl, "cannot open the frames spilled during the run");
  AtomicFileWriter out(path);
  out.write(text.data(), at);
  std::string line, body;
  std::size_t count = 0, line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty()) continue;
    const nlohmann::json f = nlohmann::json::parse(line, nullptr, false);
    if (f.is_discarded()) throw Error(ErrorKind::Input, frames_jsonl, "line " + std::to_string(line_no) + " is not JSON");
    body = (count++ ? ",\n    " : "[\n    ");
    const std::string e = f.dump(2);
    for (char c : e) {
      body += c;
      if (c == '\n') body += "    ";
    }
    out.write(body);
  }
  if (in.bad()) throw Error(ErrorKind::Input, frames_jsonl, "read failed");
  out.write(count ? std::string("\n  ]") : std::string("[]"));
  out.write(text.data() + at + quoted.size(), text.size() - at - quoted.size());
  out.commit();
}

namespace {

// Collects "tool" at the top level and the "labels" / "overlay" strings of the objects in the
// top-level "frames" array; everything else is skipped as it streams past.
class PreviousRunSax : public nlohmann::json_sax<nlohmann::json> {
 public:
  explicit PreviousRunSax(PreviousRun& out) : out_(out) {}
  bool null() override { return value(); }
  bool boolean(bool) override { return value(); }
  bool number_integer(number_integer_t) override { return value(); }
  bool number_unsigned(number_unsigned_t) override { return value(); }
  bool number_float(number_float_t, const string_t&) override { return value(); }
  bool binary(binary_t&) override { return value(); }
  bool string(string_t& v) override {
    if (depth_.size() == 1 && key_ == "tool") tool_ = v;
    if (in_frame() && (key_ == "labels" || key_ == "overlay")) out_.files.push_back(v);
    return value();
  }
  bool start_object(std::size_t) override { return open(true); }
  bool start_array(std::size_t) override { return open(false); }
  bool end_object() override { return close(); }
  bool end_array() override { return close(); }
  bool key(string_t& k) override {
    key_ = k;
    return true;
  }
  bool parse_error(std::size_t, const std::string&, const nlohmann::detail::exception&) override { return false; }
  bool tool_is_ours() const { return tool_ == "frontier-seg"; }

 private:
  struct Level {
    bool object;
    std::string key;  // the key this container is the value of ("" in arrays and at the top)
  };
  // An element of the top-level object's "frames" array: object, array, object.
  bool in_frame() const {
    return depth_.size() == 3 && depth_[0].object && !depth_[1].object && depth_[1].key == "frames" && depth_[2].object;
  }
  bool open(bool object) {
    const bool in_object = !depth_.empty() && depth_.back().object;
    depth_.push_back({object, in_object ? key_ : std::string()});
    key_.clear();
    return true;
  }
  bool close() {
    if (!depth_.empty()) depth_.pop_back();
    key_.clear();
    return true;
  }
  bool value() {
    key_.clear();
    return true;
  }
  PreviousRun& out_;
  std::vector<Level> depth_;
  std::string key_, tool_;
};

// A frame list entry we would have written — labels/<name>.png or overlay/<name>.jpg, nothing
// absolute, nothing that climbs out — in its normal form; empty when it is not one.
std::string own_output_path(const std::string& rel) {
  const fs::path p = fs::path(rel).lexically_normal();
  if (p.empty() || p.is_absolute() || p.has_root_name()) return {};
  const std::string top = p.begin()->string(), ext = p.extension().string();
  if (!((top == "labels" && ext == ".png") || (top == "overlay" && ext == ".jpg"))) return {};
  std::size_t parts = 0;
  for (const auto& part : p) {
    if (part == ".." || part == ".") return {};
    ++parts;
  }
  return parts >= 2 ? p.generic_string() : std::string();
}

}  // namespace

PreviousRun previous_run_files(std::istream& run_json) {
  PreviousRun r;
  PreviousRunSax sax(r);
  try {
    const bool ok = nlohmann::json::sax_parse(run_json, &sax);
    r.ours = ok && sax.tool_is_ours();
  } catch (const std::exception&) {  // the input adapter's own errors: not a run.json of ours
    r.ours = false;
  }
  if (!r.ours) {
    r.files.clear();
    return r;
  }
  std::vector<std::string> keep;
  for (const auto& f : r.files)
    if (std::string own = own_output_path(f); !own.empty()) keep.push_back(std::move(own));
  r.files = std::move(keep);
  return r;
}

std::size_t remove_previous_run(const std::string& outdir) {
  const fs::path dir(outdir), run_path = dir / "run.json";
  std::error_code ec;
  if (!fs::is_regular_file(run_path, ec)) return 0;
  PreviousRun prev;
  {
    std::ifstream in(run_path, std::ios::binary);
    if (!in) return 0;
    prev = previous_run_files(in);
  }
  if (!prev.ours) return 0;
  std::size_t removed = 0;
  auto drop = [&](const fs::path& p) {
    std::error_code e;
    const fs::file_status st = fs::symlink_status(p, e);
    if (!fs::is_regular_file(st) && !fs::is_symlink(st)) return;  // absent, or a folder we never wrote
    if (fs::remove(p, e)) ++removed;
    else if (e && e != std::errc::no_such_file_or_directory)
      throw Error(ErrorKind::Output, p.string(), "cannot remove the earlier run's output: " + e.message());
  };
  // Derived results first, run.json last: interrupted half way, the folder still names what is left.
  for (const char* f : {"report.html", "metrics.json", "confusion.csv", "confusion.png"}) drop(dir / f);
  // The names write_report (viz/report.cpp) gives a sampled frame's four cells.
  const std::regex report_image(R"([0-9]+_(image|gt|pred|overlay)\.jpg)");
  if (fs::is_directory(dir / "report", ec)) {
    std::vector<fs::path> imgs;
    for (fs::directory_iterator it(dir / "report", ec), end; !ec && it != end; it.increment(ec))
      if (std::regex_match(it->path().filename().string(), report_image)) imgs.push_back(it->path());
    for (const auto& p : imgs) drop(p);
    fs::remove(dir / "report", ec);  // only when empty
  }
  for (const auto& f : prev.files) drop(dir / f);
  drop(run_path);
  return removed;
}

std::vector<RunFrame> read_run_frames(const std::string& outdir) {
  const std::string path = (fs::path(outdir) / "run.json").string();
  std::error_code ec;
  if (!fs::exists(path, ec))
    throw Error(ErrorKind::Input, path, "missing: --pred must be an output folder of 'frontier-seg segment'");
  return parse_run_frames(read_file(path), outdir, path);
}

}  // namespace frontier_seg

#include "io/run_json.hpp"

#include <filesystem>
#include <fstream>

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
  std::vector<RunFrame> out;
  for (const auto& f : *it) {
    if (!f.is_object() || !f.contains("index") || !f.contains("input") || !f.contains("labels") ||
        !f["index"].is_number_unsigned() || !f["input"].is_string() || !f["labels"].is_string())
      throw Error(ErrorKind::Input, path, "frame entry " + std::to_string(out.size()) + " lacks index/input/labels");
    RunFrame r;
    r.index = f["index"].get<std::size_t>();
    r.input = f["input"].get<std::string>();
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

std::vector<RunFrame> read_run_frames(const std::string& outdir) {
  const std::string path = (fs::path(outdir) / "run.json").string();
  std::error_code ec;
  if (!fs::exists(path, ec))
    throw Error(ErrorKind::Input, path, "missing: --pred must be an output folder of 'frontier-seg segment'");
  return parse_run_frames(read_file(path), outdir, path);
}

}  // namespace frontier_seg

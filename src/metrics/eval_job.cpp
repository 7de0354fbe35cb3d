#include "metrics/eval_job.hpp"

#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "frontier_seg/error.hpp"
#include "io/atomic_file.hpp"
#include "io/label_io.hpp"
#include "io/run_json.hpp"
#include "viz/report.hpp"

namespace fs = std::filesystem;

namespace frontier_seg {

namespace {

nlohmann::json block_json(const MetricsBlock& b) {
  nlohmann::json j = {{"mIoU", b.mIoU}, {"mAcc", b.mAcc}, {"pixAcc", b.pixAcc}, {"OSE", b.OSE}, {"USE", b.USE},
                      {"OSE_norm", b.OSE_norm}, {"USE_norm", b.USE_norm}, {"flicker", b.flicker}};
  nlohmann::json pc = nlohmann::json::object();
  for (const auto& c : b.per_class) {
    if (c.pixels == 0 && c.iou == 0) continue;  // absent from the data (e.g. unused ids of --format ids)
    pc[c.name] = {{"IoU", c.iou}, {"Acc", c.acc}, {"pixels", c.pixels}};
  }
  j["per_class"] = pc;
  return j;
}

std::string confusion_csv(const MetricsBlock& b, const std::vector<std::string>& names) {
  const std::size_t c = names.size();
  std::string s = "gt\\pred";
  for (const auto& n : names) s += "," + n;
  s += ",unmatched\n";
  for (std::size_t g = 0; g < c; ++g) {
    s += names[g];
    for (std::size_t p = 0; p <= c; ++p) s += "," + std::to_string(b.confusion[g * (c + 1) + p]);
    s += "\n";
  }
  return s;
}

// Row-normalised heatmap of the classes present in the ground truth, with names on both axes.
cv::Mat confusion_image(const MetricsBlock& b, const std::vector<std::string>& names) {
  const std::size_t c = names.size();
  std::vector<std::size_t> rows;
  for (std::size_t g = 0; g < c; ++g)
    if (b.per_class[g].pixels > 0) rows.push_back(g);
  const int n = static_cast<int>(rows.size());
  const int cell = 36, margin = 150;
  cv::Mat img(margin + n * cell + 10, margin + n * cell + 10, CV_8UC3, cv::Scalar(255, 255, 255));
  for (int i = 0; i < n; ++i) {
    const std::size_t g = rows[static_cast<std::size_t>(i)];
    double tot = 0;
    for (std::size_t p = 0; p <= c; ++p) tot += static_cast<double>(b.confusion[g * (c + 1) + p]);
    for (int j = 0; j < n; ++j) {
      const double v = tot > 0 ? static_cast<double>(b.confusion[g * (c + 1) + rows[static_cast<std::size_t>(j)]]) / tot : 0;
      const int shade = static_cast<int>(255 * (1 - v));
      cv::Rect r(margin + j * cell, margin + i * cell, cell, cell);
      cv::rectangle(img, r, cv::Scalar(255, shade, shade), cv::FILLED);
      char buf[8];
      std::snprintf(buf, sizeof buf, "%.0f", 100 * v);
      cv::putText(img, buf, cv::Point(r.x + 4, r.y + 23), cv::FONT_HERSHEY_SIMPLEX, 0.4,
                  v > 0.5 ? cv::Scalar(255, 255, 255) : cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
    }
    const std::string& name = names[g];
    cv::putText(img, name.substr(0, 18), cv::Point(4, margin + i * cell + 23), cv::FONT_HERSHEY_SIMPLEX, 0.45,
                cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
    // Column labels written vertically: draw on a rotated strip.
    cv::Mat strip(cell, margin - 4, CV_8UC3, cv::Scalar(255, 255, 255));
    cv::putText(strip, name.substr(0, 18), cv::Point(2, 23), cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
    cv::Mat rot;
    cv::rotate(strip, rot, cv::ROTATE_90_COUNTERCLOCKWISE);
    rot.copyTo(img(cv::Rect(margin + i * cell, 2, cell, margin - 4)));
  }
  cv::putText(img, "rows: ground truth, columns: prediction (% of row)", cv::Point(4, img.rows - 2),
              cv::FONT_HERSHEY_SIMPLEX, 0.35, cv::Scalar(80, 80, 80), 1, cv::LINE_AA);
  return img;
}

}  // namespace

std::string markdown_table(const MetricsBlock& b, const std::string& title) {
  std::string s = "### " + title + "\n\n| Class | IoU | Acc | Pixels |\n|:--|--:|--:|--:|\n";
  char buf[256];
  for (const auto& c : b.per_class) {
    if (c.pixels == 0) continue;
    std::snprintf(buf, sizeof buf, "| %s | %.2f | %.2f | %llu |\n", c.name.c_str(), c.iou, c.acc,
                  static_cast<unsigned long long>(c.pixels));
    s += buf;
  }
  std::snprintf(buf, sizeof buf,
                "\n| mIoU | mAcc | pixAcc | OSE | USE | OSE_norm | USE_norm | flicker |\n|--:|--:|--:|--:|--:|--:|--:|--:|\n"
                "| %.2f | %.2f | %.2f | %.3f | %.3f | %.3f | %.3f | %.4f |\n",
                b.mIoU, b.mAcc, b.pixAcc, b.OSE, b.USE, b.OSE_norm, b.USE_norm, b.flicker);
  s += buf;
  return s;
}

EvalResult run_eval(const EvalJob& job) {
  const std::vector<RunFrame> frames = read_run_frames(job.pred_dir);
  if (!job.gt_dir.empty()) {
    std::error_code ec;
    if (!fs::is_directory(job.gt_dir, ec)) throw Error(ErrorKind::Input, job.gt_dir, "--gt is not a folder");
  }
  EvalResult res;
  // One layout for the whole output: the first frame whose annotation a known layout finds.
  GtFormat format = job.format;
  if (format == GtFormat::Auto && !job.gt_dir.empty()) format = GtFormat::CamVid;
  if (format == GtFormat::Auto) {
    for (const auto& f : frames)
      if ((format = detect_gt_format(f.input)) != GtFormat::Auto) break;
    if (format == GtFormat::Auto)
      throw Error(ErrorKind::Input, job.pred_dir,
                  "no frame's annotation found in a known layout (CamVid, YCOR, RUGD, RELLIS-3D); pass --gt DIR and --format");
  }
  std::unique_ptr<GroundTruth> gt;
  std::unique_ptr<Evaluator> ev;
  std::vector<ReportFrame> evaluated;
  for (const auto& f : frames) {
    const std::string name = fs::path(f.labels).stem().string();
    const std::string gpath = find_ground_truth(format, f.input, name, job.gt_dir);
    if (gpath.empty()) {
      if (!job.allow_missing)
        throw Error(ErrorKind::Input, f.input, "no ground truth found for this frame" +
                                                   (job.gt_dir.empty() ? std::string(" (known layouts; pass --gt DIR)") : " in " + job.gt_dir) +
                                                   "; --allow-missing skips such frames");
      res.missing.push_back(f.input);
      continue;
    }
    if (!gt) {
      gt = std::make_unique<GroundTruth>(format, job.colormap, job.void_id, gpath);
      ev = std::make_unique<Evaluator>(gt->class_names(), job.matching);
    }
    int gw = 0, gh = 0;
    std::vector<std::int32_t> g = gt->read(gpath, gw, gh);
    cv::Mat pred = read_label_png(f.labels);
    if (pred.cols != gw || pred.rows != gh)
      throw Error(ErrorKind::Input, f.labels, "prediction is " + std::to_string(pred.cols) + "x" + std::to_string(pred.rows) +
                                                  " but its ground truth " + gpath + " is " + std::to_string(gw) + "x" + std::to_string(gh));
    if (!pred.isContinuous()) pred = pred.clone();
    ev->add_frame(g.size(), pred.ptr<std::uint16_t>(), g.data());
    evaluated.push_back({f.input, f.labels, gpath});
  }
  if (!ev) throw Error(ErrorKind::Input, job.pred_dir, "no frame has ground truth");
  res.frames = ev->frames();
  res.class_names = gt->class_names();
  for (std::size_t c = 0; c < res.class_names.size(); ++c) res.class_rgb.push_back(gt->class_rgb(static_cast<int>(c)));
  res.temporal = ev->temporal();
  res.zeroshot = ev->zeroshot();
  res.temporal_mapping = ev->temporal_mapping();

  nlohmann::json j;
  j["frames"] = res.frames;
  j["matching"] = job.matching == Matching::Majority ? "majority" : "hungarian";
  if (job.temporal) j["temporal"] = block_json(res.temporal);
  if (job.zeroshot) j["zeroshot"] = block_json(res.zeroshot);
  j["missing_ground_truth"] = res.missing;
  // How this evaluation was made, so `frontier-seg report` can redo it.
  j["eval"] = {{"pred", fs::absolute(job.pred_dir).string()},
               {"gt", job.gt_dir.empty() ? "" : fs::absolute(job.gt_dir).string()},
               {"format", format_name(format)}, {"colormap", job.colormap.empty() ? "" : fs::absolute(job.colormap).string()},
               {"void", job.void_id}, {"allow_missing", job.allow_missing}, {"ontology", gt->ontology()}};
  res.json_path = job.out_json.empty() ? (fs::path(job.pred_dir) / "metrics.json").string() : job.out_json;
  const fs::path out_dir = fs::absolute(res.json_path).parent_path();
  ensure_writable_dir(out_dir.string());
  write_text_atomic(res.json_path, j.dump(2) + "\n");
  const MetricsBlock& main_block = job.temporal ? res.temporal : res.zeroshot;
  write_text_atomic((out_dir / "confusion.csv").string(), confusion_csv(main_block, res.class_names));
  write_image_atomic((out_dir / "confusion.png").string(), confusion_image(main_block, res.class_names));
  if (job.report) res.report_path = write_report(out_dir.string(), res, *gt, evaluated);
  return res;
}

EvalResult run_report(const std::string& outdir) {
  const std::string path = (fs::path(outdir) / "metrics.json").string();
  std::error_code ec;
  if (!fs::exists(path, ec))
    throw Error(ErrorKind::Input, path, "missing: run 'frontier-seg eval --pred " + outdir + "' first (or 'eval --report')");
  nlohmann::json j = nlohmann::json::parse(read_file(path), nullptr, false);
  if (j.is_discarded() || !j.is_object() || !j.contains("eval") || !j["eval"].is_object())
    throw Error(ErrorKind::Input, path, "not a metrics.json written by 'frontier-seg eval' (run eval first)");
  const auto& e = j["eval"];
  EvalJob job;
  try {
    job.pred_dir = e.at("pred").get<std::string>();
    job.gt_dir = e.at("gt").get<std::string>();
    job.format = parse_gt_format(e.at("format").get<std::string>());
    job.colormap = e.at("colormap").get<std::string>();
    job.void_id = e.at("void").get<int>();
    job.allow_missing = e.at("allow_missing").get<bool>();
  } catch (const nlohmann::json::exception&) {
    throw Error(ErrorKind::Input, path, "its \"eval\" record is incomplete");
  }
  job.out_json = path;
  job.matching = j.value("matching", std::string("majority")) == "hungarian" ? Matching::Hungarian : Matching::Majority;
  job.report = true;
  return run_eval(job);
}

}  // namespace frontier_seg

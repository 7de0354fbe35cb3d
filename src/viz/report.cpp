#include "viz/report.hpp"

#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>  // the IMWRITE_ constants only
#include <opencv2/imgproc.hpp>

#include "io/atomic_file.hpp"
#include "io/bag/bag_reader.hpp"
#include "io/frame_source.hpp"
#include "io/image_codec.hpp"
#include "io/label_io.hpp"
#include "viz/palette.hpp"

namespace fs = std::filesystem;

namespace frontier_seg {

namespace {

std::string esc(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '<') o += "&lt;";
    else if (c == '>') o += "&gt;";
    else if (c == '&') o += "&amp;";
    else if (c == '"') o += "&quot;";
    else o += c;
  }
  return o;
}

// The frame behind a run.json input: a file, frame N of a video ("path#N") or message N of a
// bag's topic ("bag#topic#N").
cv::Mat load_input(const std::string& input) {
  const std::size_t hash = input.rfind('#');
  try {
    if (hash == std::string::npos || fs::exists(input)) return read_image(input, ImageRead::color);
    const std::size_t n = std::stoul(input.substr(hash + 1));
    std::string path = input.substr(0, hash), topic;
    const std::size_t h2 = path.rfind('#');
    if (h2 != std::string::npos && bag::is_bag_path(path.substr(0, h2))) {
      topic = path.substr(h2 + 1);
      path.resize(h2);
    }
    auto src = FrameSource::open(path, 1, topic);
    cv::Mat m;
    FrameRef r;
    while (src->next(m, r))
      if (r.input == input || (r.message_index >= 0 ? static_cast<std::size_t>(r.message_index) : r.index) > n) break;
    return r.input == input ? m : cv::Mat();
  } catch (const std::exception&) {
    return cv::Mat();
  }
}

cv::Mat thumb(const cv::Mat& m, int width, int interp) {
  cv::Mat o;
  cv::resize(m, o, cv::Size(width, std::max(1, m.rows * width / std::max(1, m.cols))), 0, 0, interp);
  return o;
}

std::string table_html(const MetricsBlock& b, const std::string& title) {
  char buf[512];
  std::string s = "<h3>" + esc(title) + "</h3><table><tr><th>mIoU</th><th>mAcc</th><th>pixAcc</th><th>OSE</th><th>USE</th><th>flicker</th></tr>";
  std::snprintf(buf, sizeof buf, "<tr><td>%.2f</td><td>%.2f</td><td>%.2f</td><td>%.3f</td><td>%.3f</td><td>%.4f</td></tr></table>",
                b.mIoU, b.mAcc, b.pixAcc, b.OSE, b.USE, b.flicker);
  s += buf;
  s += "<table><tr><th>class</th><th>IoU</th><th>Acc</th><th>pixels</th></tr>";
  for (const auto& c : b.per_class) {
    if (c.pixels == 0) continue;
    std::snprintf(buf, sizeof buf, "<tr><td>%s</td><td>%.2f</td><td>%.2f</td><td>%llu</td></tr>", esc(c.name).c_str(), c.iou,
                  c.acc, static_cast<unsigned long long>(c.pixels));
    s += buf;
  }
  return s + "</table>";
}

}  // namespace

std::string write_report(const std::string& outdir, const EvalResult& r, const GroundTruth& gt,
                         const std::vector<ReportFrame>& frames, int samples) {
  const std::string dir = (fs::path(outdir) / "report").string();
  ensure_writable_dir(dir);
  std::string rows;
  const int n = static_cast<int>(frames.size());
  const int k = std::min(samples, n);
  for (int s = 0; s < k; ++s) {
    const int i = k > 1 ? static_cast<int>(static_cast<long long>(s) * (n - 1) / (k - 1)) : 0;
    const ReportFrame& f = frames[static_cast<std::size_t>(i)];
    cv::Mat lab = read_label_png(f.labels);
    int gw = 0, gh = 0;
    std::vector<std::int32_t> g = gt.read(f.gt, gw, gh);
    cv::Mat gtc(gh, gw, CV_8UC3), pred(lab.size(), CV_8UC3);
    for (int y = 0; y < gh; ++y)
      for (int x = 0; x < gw; ++x) {
        const int c = g[static_cast<std::size_t>(y) * gw + x];
        const auto rgb = gt.class_rgb(c);
        gtc.at<cv::Vec3b>(y, x) = c < 0 ? cv::Vec3b(0, 0, 0) : cv::Vec3b(static_cast<uchar>(rgb[2]), static_cast<uchar>(rgb[1]), static_cast<uchar>(rgb[0]));
      }
    // The prediction in ground-truth colours through the sequence-wide mapping.
    for (int y = 0; y < lab.rows; ++y)
      for (int x = 0; x < lab.cols; ++x) {
        const int id = lab.at<std::uint16_t>(y, x);
        const int c = id < static_cast<int>(r.temporal_mapping.size()) ? r.temporal_mapping[static_cast<std::size_t>(id)] : -1;
        const auto rgb = gt.class_rgb(c);
        pred.at<cv::Vec3b>(y, x) = c < 0 ? cv::Vec3b(255, 255, 255) : cv::Vec3b(static_cast<uchar>(rgb[2]), static_cast<uchar>(rgb[1]), static_cast<uchar>(rgb[0]));
      }
    cv::Mat img = load_input(f.input);
    if (img.empty() || img.size() != lab.size()) img = cv::Mat(lab.size(), CV_8UC3, cv::Scalar(40, 40, 40));
    const cv::Mat ov = overlay(img, lab);
    const int tw = 320;
    const std::string base = "report/" + std::to_string(i) + "_";
    const std::vector<std::pair<std::string, cv::Mat>> cells = {
        {"image", thumb(img, tw, cv::INTER_AREA)},
        {"gt", thumb(gtc, tw, cv::INTER_NEAREST)},
        {"pred", thumb(pred, tw, cv::INTER_NEAREST)},
        {"overlay", thumb(ov, tw, cv::INTER_AREA)}};
    rows += "<tr><td class=name>" + esc(fs::path(f.labels).stem().string()) + "</td>";
    for (const auto& c : cells) {
      write_image_atomic((fs::path(outdir) / (base + c.first + ".jpg")).string(), c.second, {cv::IMWRITE_JPEG_QUALITY, 88});
      rows += "<td><img src=\"" + base + c.first + ".jpg\" alt=\"" + c.first + "\"></td>";
    }
    rows += "</tr>\n";
  }
  std::string html =
      "<!doctype html><html><head><meta charset=utf-8><title>Frontier-Seg report</title><style>"
      "body{font-family:sans-serif;margin:20px;background:#fafafa}table{border-collapse:collapse;margin:8px 0}"
      "td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}td img{display:block}.name{font-size:12px}"
      "</style></head><body><h1>Frontier-Seg report</h1>";
  html += "<p>" + std::to_string(r.frames) + " frames evaluated";
  if (!r.missing.empty()) html += ", " + std::to_string(r.missing.size()) + " without ground truth";
  html += ". Prediction column: clusters drawn in the colour of the class the sequence-wide mapping gives them (white: unmatched).</p>";
  html += "<table id=strip><tr><th>frame</th><th>image</th><th>ground truth</th><th>prediction</th><th>overlay</th></tr>\n" + rows + "</table>";
  html += table_html(r.temporal, "Temporal (one mapping for the sequence)");
  html += table_html(r.zeroshot, "Zero-shot (one mapping per frame)");
  html += "<h3>Confusion (temporal)</h3><img id=confusion src=\"confusion.png\" alt=\"confusion\"></body></html>\n";
  const std::string path = (fs::path(outdir) / "report.html").string();
  write_text_atomic(path, html);
  return path;
}

}  // namespace frontier_seg

#include "io/frame_source.hpp"

#include <algorithm>
#include <iterator>
#include <cctype>
#include <filesystem>
#include <map>
#include <opencv2/imgproc.hpp>
#include <unistd.h>
#include <opencv2/videoio.hpp>  // the CAP_PROP_ constants only
#include <sstream>

#include "frontier_seg/error.hpp"
#include "io/atomic_file.hpp"
#include "io/bag/bag_reader.hpp"
#include "io/bag/bag_source.hpp"
#include "io/image_codec.hpp"
#include "io/modules.hpp"
#include "io/opencv_module.hpp"
#include "io/video_source.hpp"
#include "io/walk.hpp"

namespace fs = std::filesystem;

namespace frontier_seg {

static std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// A folder's frames: PNG and JPEG decode natively, the rest through OpenCV's readers (a 16-bit
// TIFF as 8-bit colour, its top 8 bits, as a 16-bit PNG is).
static constexpr const char* kImageExtensions[] = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".ppm", ".pgm", ".pnm"};

bool is_image_path(const std::string& path) {
  const std::string ext = lower(fs::path(path).extension().string());
  return std::any_of(std::begin(kImageExtensions), std::end(kImageExtensions), [&](const char* e) { return ext == e; });
}

bool natural_less(const std::string& a, const std::string& b) {
  std::size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    const bool da = std::isdigit(static_cast<unsigned char>(a[i])) != 0;
    const bool db = std::isdigit(static_cast<unsigned char>(b[j])) != 0;
    if (da && db) {
      std::size_t i2 = i, j2 = j;
      while (i2 < a.size() && std::isdigit(static_cast<unsigned char>(a[i2]))) ++i2;
      while (j2 < b.size() && std::isdigit(static_cast<unsigned char>(b[j2]))) ++j2;
      // Compare digit runs by value: strip leading zeros, then length, then lexicographically.
      std::size_t ia = i, jb = j;
      while (ia + 1 < i2 && a[ia] == '0') ++ia;
      while (jb + 1 < j2 && b[jb] == '0') ++jb;
      if (i2 - ia != j2 - jb) return (i2 - ia) < (j2 - jb);
      const int c = a.compare(ia, i2 - ia, b, jb, j2 - jb);
      if (c != 0) return c < 0;
      if (i2 - i != j2 - j) return (i2 - i) < (j2 - j);  // "01" vs "1": fewer zeros first
      i = i2;
      j = j2;
    } else {
      if (a[i] != b[j]) return a[i] < b[j];
      ++i;
      ++j;
    }
  }
  return (a.size() - i) < (b.size() - j);
}

std::vector<std::string> unique_names(const std::vector<std::string>& paths) {
  std::map<std::string, int> count;
  std::vector<std::string> stems;
  stems.reserve(paths.size());
  for (const auto& p : paths) {
    stems.push_back(fs::path(p).stem().string());
    ++count[stems.back()];
  }
  // Deepest common folder of all paths, so derived names stay short.
  fs::path common;
  bool first = true;
  for (const auto& p : paths) {
    fs::path parent = fs::path(p).lexically_normal().parent_path();
    if (first) {
      common = parent;
      first = false;
      continue;
    }
    fs::path next;
    auto a = common.begin();
    auto b = parent.begin();
    for (; a != common.end() && b != parent.end() && *a == *b; ++a, ++b) next /= *a;
    common = next;
  }
  std::vector<std::string> names(paths.size());
  std::map<std::string, int> used;
  for (std::size_t i = 0; i < paths.size(); ++i) {
    std::string name = stems[i];
    if (count[name] > 1) {
      fs::path rel = fs::path(paths[i]).lexically_normal().lexically_relative(common);
      std::string r = rel.replace_extension().generic_string();
      for (char& c : r)
        if (c == '/' || c == '\\' || c == ':') c = '_';
      name = r;
    }
    // Still colliding (a.png and a.jpg in one folder): number them.
    std::string unique = name;
    for (int n = used[name]; used.count(unique) && used[unique] > 0; ++n) unique = name + "_" + std::to_string(n + 1);
    ++used[name];
    used[unique] = 1;
    names[i] = unique;
  }
  return names;
}

namespace {

class FileListSource : public FrameSource {
 public:
  FileListSource(std::vector<std::string> paths, int stride) {
    for (std::size_t i = 0; i < paths.size(); i += static_cast<std::size_t>(stride)) paths_.push_back(paths[i]);
    names_ = unique_names(paths_);
  }
  bool next(cv::Mat& bgr, FrameRef& ref) override {
    if (pos_ >= paths_.size()) return false;
    const std::size_t i = pos_++;
    ref.index = i;
    ref.input = paths_[i];
    ref.name = names_[i];
    std::error_code ec;
    if (!fs::is_regular_file(paths_[i], ec)) throw Error(ErrorKind::Input, paths_[i], "frame file does not exist");
    try {
      bgr = read_image(paths_[i], ImageRead::color);
    } catch (const cv::Exception&) {
      bgr.release();
    }
    if (bgr.empty()) throw Error(ErrorKind::Input, paths_[i], "cannot decode image (corrupt or unsupported format)");
    return true;
  }
  bool skip(FrameRef& ref) override {
    if (pos_ >= paths_.size()) return false;
    const std::size_t i = pos_++;
    ref.index = i;
    ref.input = paths_[i];
    ref.name = names_[i];
    return true;
  }
  std::size_t size_hint() const override { return paths_.size(); }
  bool seek(std::size_t i) override {
    if (i > paths_.size()) return false;
    pos_ = i;
    return true;
  }

 private:
  std::vector<std::string> paths_, names_;
  std::size_t pos_ = 0;
};

// A camera device (V4L2), read live through OpenCV; video files are VideoFileSource.
class CameraSource : public FrameSource {
 public:
  CameraSource(const std::string& path, int stride) : cv_(opencv_module("a V4L2 camera")), path_(path), stride_(stride) {
    cap_ = cv_.camera_open(path);
    if (!cap_) throw Error(ErrorKind::Input, path, "cannot open the camera device (V4L2)");
    fps_ = cv_.camera_get(cap_, cv::CAP_PROP_FPS) / stride;
    double n = cv_.camera_get(cap_, cv::CAP_PROP_FRAME_COUNT);
    if (n > 0) hint_ = static_cast<std::size_t>((n + stride - 1) / stride);
    stem_ = fs::path(path).stem().string();
  }
  ~CameraSource() override { cv_.camera_close(cap_); }
  CameraSource(const CameraSource&) = delete;
  CameraSource& operator=(const CameraSource&) = delete;
  bool skip(FrameRef& ref) override {
    for (;;) {
      if (!cv_.camera_grab(cap_)) return false;
      const std::size_t decoded = decoded_++;
      if (decoded % static_cast<std::size_t>(stride_) != 0) continue;
      fill(ref, decoded);
      return true;
    }
  }
  bool next(cv::Mat& bgr, FrameRef& ref) override {
    for (;;) {
      cv::Mat f;
      if (!cv_.camera_read(cap_, f) || f.empty()) return false;
      const std::size_t decoded = decoded_++;
      if (decoded % static_cast<std::size_t>(stride_) != 0) continue;
      fill(ref, decoded);
      if (f.channels() == 1) cv::cvtColor(f, bgr, cv::COLOR_GRAY2BGR);
      else if (f.channels() == 4) cv::cvtColor(f, bgr, cv::COLOR_BGRA2BGR);
      else bgr = f;
      return true;
    }
  }
  std::size_t size_hint() const override { return hint_; }
  double fps() const override { return fps_ > 0 && fps_ < 1000 ? fps_ : 0; }

 private:
  double fps_ = 0;
  void fill(FrameRef& ref, std::size_t decoded) {
    ref.index = index_++;
    ref.input = path_ + "#" + std::to_string(decoded);
    char buf[32];
    std::snprintf(buf, sizeof buf, "_%06zu", decoded);
    ref.name = stem_ + buf;
  }
  const OpenCvModule& cv_;
  std::string path_;
  int stride_;
  void* cap_ = nullptr;
  std::size_t decoded_ = 0, index_ = 0, hint_ = 0;
  std::string stem_;
};

}  // namespace

std::vector<std::string> parse_list_file(const std::string& text, const std::string& path) {
  std::istringstream in(text);
  std::string line;
  std::vector<std::string> out;
  const fs::path base = fs::path(path).parent_path();
  std::size_t lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::size_t a = line.find_first_not_of(" \t");
    if (a == std::string::npos) continue;
    std::size_t b = line.find_last_not_of(" \t");
    line = line.substr(a, b - a + 1);
    if (line[0] == '#') continue;
    if (line.find('\0') != std::string::npos)
      throw Error(ErrorKind::Input, path, "line " + std::to_string(lineno) + " contains a NUL byte");
    fs::path p(line);
    if (p.is_relative()) p = base / p;
    out.push_back(p.lexically_normal().string());
  }
  if (out.empty()) throw Error(ErrorKind::Input, path, "list file names no frames");
  return out;
}

// A dataset's root given as the input (CamVid/, RUGD_sample-data/, a RELLIS-3D sequence) holds its
// label images beside its frames: the label folders of the layouts `eval` pairs are not frames.
static bool in_label_folder(const fs::path& rel) {
  for (auto it = rel.begin(); it != rel.end() && std::next(it) != rel.end(); ++it) {
    const std::string d = lower(it->string());
    auto ends = [&](const std::string& s) { return d.size() >= s.size() && d.compare(d.size() - s.size(), s.size(), s) == 0; };
    if (ends("annot") || ends("annotations") || ends("_label_id") || ends("_label_color")) return true;
  }
  return false;
}

std::unique_ptr<FrameSource> FrameSource::open(const std::string& input, int stride, const std::string& topic) {
  if (stride <= 0) throw Error(ErrorKind::InvalidArgument, "", "--stride must be >= 1");
  std::error_code ec;
  if (input.empty()) throw Error(ErrorKind::Input, input, "no input given");
  if (!fs::exists(input, ec)) throw Error(ErrorKind::Input, input, "input does not exist");
  if (bag::is_bag_path(input)) return open_bag_source(input, topic, stride);
  if (!topic.empty()) throw Error(ErrorKind::InvalidArgument, input, "--topic applies to bags (.bag, .mcap, .db3, rosbag2 folders) only");
  if (fs::is_directory(input, ec)) {
    std::vector<std::string> paths;
    fs::directory_iterator it(input, ec), end;
    if (ec) throw Error(ErrorKind::Input, input, "cannot list folder: " + ec.message());
    for (; it != end; it.increment(ec)) {
      if (ec) throw Error(ErrorKind::Input, input, "cannot list folder: " + ec.message());
      if (it->is_regular_file(ec) && is_image_path(it->path().string())) paths.push_back(it->path().string());
    }
    bool nested = false;
    std::size_t label_images = 0;
    if (paths.empty()) {
      // One folder per frame (YCOR: iidNNNNNN/{rgb.jpg,labels.png}): the frames are the images of
      // the sub-folders; where a folder holds an `rgb.*` image, only that one (the rest are labels).
      nested = true;
      std::map<std::string, std::vector<std::string>> by_dir;
      walk_files(input, [&](const std::string& f) {
        if (!is_image_path(f)) return;
        if (in_label_folder(fs::path(f).lexically_relative(input)))
          ++label_images;
        else
          by_dir[fs::path(f).parent_path().string()].push_back(f);
      });
      for (auto& kv : by_dir) {
        std::vector<std::string> rgb;
        for (const auto& f : kv.second)
          if (lower(fs::path(f).stem().string()) == "rgb") rgb.push_back(f);
        const auto& take = rgb.empty() ? kv.second : rgb;
        paths.insert(paths.end(), take.begin(), take.end());
      }
    }
    if (paths.empty()) {
      std::string exts;
      for (const char* e : kImageExtensions) exts += (exts.empty() ? "" : ", ") + std::string(e);
      throw Error(ErrorKind::Input, input,
                  "folder holds no images (" + exts + "), nor do its sub-folders" +
                      (label_images ? " other than " + std::to_string(label_images) +
                                          " in label folders (*annot, *annotations, *_label_id, *_label_color), which are not frames"
                                    : std::string()));
    }
    const fs::path base(input);
    std::sort(paths.begin(), paths.end(), [&](const std::string& a, const std::string& b) {
      if (!nested) return natural_less(fs::path(a).filename().string(), fs::path(b).filename().string());
      return natural_less(fs::path(a).lexically_relative(base).string(), fs::path(b).lexically_relative(base).string());
    });
    return std::make_unique<FileListSource>(std::move(paths), stride);
  }
  const std::string ext = lower(fs::path(input).extension().string());
  if (ext == ".txt" || ext == ".lst" || ext == ".list")
    return std::make_unique<FileListSource>(parse_list_file(read_file(input), input), stride);
  if (is_image_path(input)) return std::make_unique<FileListSource>(std::vector<std::string>{input}, 1);
  if (::access(input.c_str(), R_OK) != 0) throw Error(ErrorKind::Input, input, "input is not readable");
  if (input.rfind("/dev/video", 0) == 0) return std::make_unique<CameraSource>(input, stride);
#ifdef FS_VIDEO_BUILTIN
  return std::make_unique<VideoFileSource>(input, stride);
#else
  using Open = FrameSource* (*)(const std::string&, int);
  const auto open = reinterpret_cast<Open>(module_symbol("libfrontier_seg_video.so", "frontier_seg_open_video", "decoding a video file"));
  return std::unique_ptr<FrameSource>(open(input, stride));
#endif
}

}  // namespace frontier_seg

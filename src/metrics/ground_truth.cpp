#include "metrics/ground_truth.hpp"

#include <filesystem>
#include <iterator>
#include <mutex>
#include <sstream>

#include "frontier_seg/error.hpp"
#include "io/atomic_file.hpp"
#include "io/image_codec.hpp"
#include "io/indexed_png.hpp"
#include "io/walk.hpp"
#include "viz/palette.hpp"

namespace fs = std::filesystem;

namespace frontier_seg {

namespace {

const char* const kCamVidNames[] = {"Sky", "Building", "Pole", "Road", "Pavement", "Tree",
                                    "SignSymbol", "Fence", "Car", "Pedestrian", "Bicyclist"};
const int kCamVidRgb[][3] = {{128, 128, 128}, {128, 0, 0},   {192, 192, 128}, {128, 64, 128},
                             {60, 40, 222},   {128, 128, 0}, {192, 128, 128}, {64, 64, 128},
                             {64, 0, 128},    {64, 64, 0},   {0, 128, 192}};

// The ontologies of YCOR, RUGD and RELLIS-3D are fixed by their releases, so a copy of the data
// without its ontology file still scores (the tables below give what the shared data's files
// give). YCOR's labels.png carry the release's palette (index -> colour, the same in all 300
// shared frames): only a file with exactly these colours takes these names, since ids alone do
// not say which dataset a palette PNG belongs to. Index 0 is void in each. YCOR's colours are its release palette (what has_ycor_palette checks);
// RUGD's are its annotation colours; RELLIS-3D's those of its label_color PNGs, as RGB
// (unmannedlab/RELLIS-3D, rellis.yaml; its ids are sparse).
const ColormapEntry kYcor[] = {{0, "void", {255, 255, 255}},         {1, "smooth_trail", {178, 176, 153}},
                               {2, "traversable_grass", {128, 255, 0}}, {3, "rough_trail", {156, 76, 30}},
                               {4, "non_traversable", {255, 0, 128}},   {5, "obstacle", {255, 0, 0}},
                               {6, "low_vegetation", {0, 160, 0}},      {7, "high_vegetation", {40, 80, 0}},
                               {8, "sky", {1, 88, 255}}};
const ColormapEntry kRugd[] = {{0, "void", {0, 0, 0}},          {1, "dirt", {108, 64, 20}},       {2, "sand", {255, 229, 204}},
                               {3, "grass", {0, 102, 0}},        {4, "tree", {0, 255, 0}},         {5, "pole", {0, 153, 153}},
                               {6, "water", {0, 128, 255}},      {7, "sky", {0, 0, 255}},          {8, "vehicle", {255, 255, 0}},
                               {9, "container/generic-object", {255, 0, 127}}, {10, "asphalt", {64, 64, 64}},
                               {11, "gravel", {255, 128, 0}},    {12, "building", {255, 0, 0}},    {13, "mulch", {153, 76, 0}},
                               {14, "rock-bed", {102, 102, 0}},  {15, "log", {102, 0, 0}},         {16, "bicycle", {0, 255, 128}},
                               {17, "person", {204, 153, 255}},  {18, "fence", {102, 0, 204}},     {19, "bush", {255, 153, 204}},
                               {20, "sign", {0, 102, 102}},      {21, "rock", {153, 204, 255}},    {22, "bridge", {102, 255, 255}},
                               {23, "concrete", {101, 101, 11}}, {24, "picnic-table", {114, 85, 47}}};
const ColormapEntry kRellis[] = {{0, "void", {0, 0, 0}},          {1, "dirt", {108, 64, 20}},      {3, "grass", {0, 102, 0}},
                                 {4, "tree", {0, 255, 0}},        {5, "pole", {0, 153, 153}},      {6, "water", {0, 128, 255}},
                                 {7, "sky", {0, 0, 255}},         {8, "vehicle", {255, 255, 0}},   {9, "object", {255, 0, 127}},
                                 {10, "asphalt", {64, 64, 64}},   {12, "building", {255, 0, 0}},   {15, "log", {102, 0, 0}},
                                 {17, "person", {204, 153, 255}}, {18, "fence", {102, 0, 204}},    {19, "bush", {255, 153, 204}},
                                 {23, "concrete", {170, 170, 170}}, {27, "barrier", {41, 121, 255}}, {31, "puddle", {134, 255, 239}},
                                 {33, "mud", {99, 66, 34}},       {34, "rubble", {110, 22, 138}}};

// Whether the PNG's palette begins with YCOR's release palette.
bool has_ycor_palette(const std::string& png) {
  std::vector<std::uint8_t> pal;
  int w = 0, h = 0;
  try {
    read_png_indices(png, w, h, &pal);
  } catch (const Error&) {
    return false;
  }
  if (pal.size() < 3 * std::size(kYcor)) return false;
  for (std::size_t i = 0; i < std::size(kYcor); ++i)
    for (std::size_t c = 0; c < 3; ++c)
      if (pal[i * 3 + c] != kYcor[i].rgb[c]) return false;
  return true;
}

std::uint32_t pack(int r, int g, int b) {
  return (static_cast<std::uint32_t>(r) << 16) | (static_cast<std::uint32_t>(g) << 8) | static_cast<std::uint32_t>(b);
}

// The layouts whose annotation is found from the frame's own path, in the order they are tried.
constexpr GtFormat kKnownLayouts[] = {GtFormat::CamVid, GtFormat::Ycor, GtFormat::Rugd, GtFormat::Rellis};

// Looks for `file` in the folders above `start` (up to 5 levels).
std::string find_upwards(const std::string& start, const std::vector<std::string>& files) {
  fs::path p = fs::absolute(fs::path(start)).parent_path();
  for (int i = 0; i < 6 && !p.empty(); ++i) {
    for (const auto& f : files) {
      std::error_code ec;
      if (fs::is_regular_file(p / f, ec)) return (p / f).string();
    }
    if (p == p.parent_path()) break;
    p = p.parent_path();
  }
  return "";
}

}  // namespace

GtFormat parse_gt_format(const std::string& s) {
  if (s == "auto") return GtFormat::Auto;
  if (s == "ycor") return GtFormat::Ycor;
  if (s == "camvid") return GtFormat::CamVid;
  if (s == "rugd") return GtFormat::Rugd;
  if (s == "rellis") return GtFormat::Rellis;
  if (s == "ids") return GtFormat::Ids;
  if (s == "color") return GtFormat::Color;
  throw Error(ErrorKind::InvalidArgument, "", "unknown --format '" + s + "' (auto, camvid, rugd, rellis, ycor, ids or color)");
}

const char* format_name(GtFormat f) {
  switch (f) {
    case GtFormat::Auto: return "auto";
    case GtFormat::CamVid: return "camvid";
    case GtFormat::Ycor: return "ycor";
    case GtFormat::Rugd: return "rugd";
    case GtFormat::Rellis: return "rellis";
    case GtFormat::Ids: return "ids";
    case GtFormat::Color: return "color";
  }
  return "?";
}

std::vector<ColormapEntry> parse_colormap(const std::string& text, const std::string& path) {
  std::istringstream in(text);
  std::string line;
  std::vector<ColormapEntry> out;
  int lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    const std::size_t a = line.find_first_not_of(" \t\r");
    if (a == std::string::npos || line[a] == '#') continue;
    std::istringstream ls(line);
    ColormapEntry e;
    std::string rest;
    if (!(ls >> e.id >> e.name >> e.rgb[0] >> e.rgb[1] >> e.rgb[2]))
      throw Error(ErrorKind::Input, path, "line " + std::to_string(lineno) + ": expected 'id name R G B'");
    if (e.id < 0 || e.id > 255)
      throw Error(ErrorKind::Input, path, "line " + std::to_string(lineno) + ": id must be 0..255");
    for (int c : e.rgb)
      if (c < 0 || c > 255) throw Error(ErrorKind::Input, path, "line " + std::to_string(lineno) + ": colour values must be 0..255");
    for (const auto& o : out)
      if (o.id == e.id) throw Error(ErrorKind::Input, path, "line " + std::to_string(lineno) + ": duplicate id " + std::to_string(e.id));
    out.push_back(e);
  }
  if (out.empty()) throw Error(ErrorKind::Input, path, "colour map has no entries");
  return out;
}

std::vector<ColormapEntry> read_colormap(const std::string& path) { return parse_colormap(read_file(path), path); }

GroundTruth::GroundTruth(GtFormat format, const std::string& colormap, int void_id, const std::string& first_gt)
    : format_(format), ontology_(colormap) {
  id_to_class_.fill(-2);
  auto from_entries = [&](const std::vector<ColormapEntry>& entries, int void_of_map, const std::string& path) {
    for (const auto& e : entries) {
      if (e.id == void_of_map) {
        id_to_class_[static_cast<std::size_t>(e.id)] = -1;
        colour_to_class_[pack(e.rgb[0], e.rgb[1], e.rgb[2])] = -1;
        continue;
      }
      const auto c = static_cast<std::int32_t>(names_.size());
      names_.push_back(e.name);
      rgb_.push_back(e.rgb);
      id_to_class_[static_cast<std::size_t>(e.id)] = c;
      const std::uint32_t key = pack(e.rgb[0], e.rgb[1], e.rgb[2]);
      if (colour_to_class_.count(key))
        throw Error(ErrorKind::Input, path, "two classes share the colour " + std::to_string(e.rgb[0]) + " " +
                                                std::to_string(e.rgb[1]) + " " + std::to_string(e.rgb[2]));
      colour_to_class_[key] = c;
    }
  };
  auto from_colormap = [&](const std::string& path, int void_of_map) { from_entries(read_colormap(path), void_of_map, path); };
  switch (format) {
    case GtFormat::CamVid:
      if (!colormap.empty()) {
        from_colormap(colormap, 11);
      } else {
        for (int c = 0; c < 11; ++c) {
          names_.push_back(kCamVidNames[c]);
          rgb_.push_back({kCamVidRgb[c][0], kCamVidRgb[c][1], kCamVidRgb[c][2]});
          id_to_class_[static_cast<std::size_t>(c)] = c;
        }
        id_to_class_[11] = -1;
      }
      break;
    case GtFormat::Rugd:
    case GtFormat::Rellis:
    case GtFormat::Ycor: {
      std::string cm = colormap;
      const bool rugd = format == GtFormat::Rugd;
      if (cm.empty())
        cm = find_upwards(first_gt, rugd ? std::vector<std::string>{"RUGD_annotation-colormap.txt"}
                                         : std::vector<std::string>{"classes.txt", "ontology.txt"});
      if (!cm.empty()) {
        from_colormap(cm, 0);
        ontology_ = cm;
        break;
      }
      if (format == GtFormat::Ycor && !has_ycor_palette(first_gt))
        throw Error(ErrorKind::InvalidArgument, first_gt,
                    "cannot find the YCOR ontology (classes.txt) above the annotations, and their palette is not the YCOR "
                    "release's; pass it with --colormap");
      const std::vector<ColormapEntry> builtin = format == GtFormat::Ycor ? std::vector<ColormapEntry>(std::begin(kYcor), std::end(kYcor))
                                                 : rugd ? std::vector<ColormapEntry>(std::begin(kRugd), std::end(kRugd))
                                                        : std::vector<ColormapEntry>(std::begin(kRellis), std::end(kRellis));
      ontology_ = std::string("built-in ") + (format == GtFormat::Ycor ? "YCOR" : rugd ? "RUGD" : "RELLIS-3D");
      from_entries(builtin, 0, "");
      break;
    }
    case GtFormat::Color:
      if (colormap.empty()) throw Error(ErrorKind::InvalidArgument, "", "--format color needs --colormap FILE");
      from_colormap(colormap, void_id);
      break;
    case GtFormat::Auto:
      throw Error(ErrorKind::InvalidArgument, first_gt, "annotation layout not recognised; pass --format");
    case GtFormat::Ids:
      if (!colormap.empty()) {
        from_colormap(colormap, void_id);
      } else {
        for (int id = 0; id < 256; ++id) {
          if (id == void_id) {
            id_to_class_[static_cast<std::size_t>(id)] = -1;
            continue;
          }
          id_to_class_[static_cast<std::size_t>(id)] = static_cast<std::int32_t>(names_.size());
          names_.push_back(std::to_string(id));
          const cv::Vec3b c = palette_color(id);
          rgb_.push_back({c[2], c[1], c[0]});
        }
      }
      break;
  }
}

std::array<int, 3> GroundTruth::class_rgb(int c) const {
  if (c >= 0 && c < static_cast<int>(rgb_.size())) return rgb_[static_cast<std::size_t>(c)];
  return {0, 0, 0};
}

std::vector<std::int32_t> GroundTruth::read(const std::string& path, int& width, int& height) const {
  if (format_ == GtFormat::Ycor) {
    const std::vector<std::uint8_t> ids = read_png_indices(path, width, height);
    return ids_to_classes(ids.data(), width, height, path);
  }
  const bool colour = format_ == GtFormat::Color || format_ == GtFormat::Rugd;
  cv::Mat m;
  try {
    m = read_image(path, colour ? ImageRead::color : ImageRead::unchanged);
  } catch (const cv::Exception&) {
    m.release();
  }
  if (m.empty()) throw Error(ErrorKind::Input, path, "cannot read annotation image");
  width = m.cols;
  height = m.rows;
  if (colour) {
    std::vector<std::int32_t> out(static_cast<std::size_t>(m.rows) * m.cols);
    std::uint32_t last_key = 0xffffffff;
    std::int32_t last = -2;
    for (int y = 0; y < m.rows; ++y) {
      const cv::Vec3b* r = m.ptr<cv::Vec3b>(y);
      for (int x = 0; x < m.cols; ++x) {
        const std::uint32_t key = pack(r[x][2], r[x][1], r[x][0]);
        if (key != last_key) {
          auto it = colour_to_class_.find(key);
          if (it == colour_to_class_.end())
            throw Error(ErrorKind::Input, path,
                        "unknown label colour " + std::to_string(r[x][2]) + " " + std::to_string(r[x][1]) + " " +
                            std::to_string(r[x][0]) + " (RGB) at x=" + std::to_string(x) + " y=" + std::to_string(y) +
                            "; it is not in the colour map");
          last_key = key;
          last = it->second;
        }
        out[static_cast<std::size_t>(y) * m.cols + x] = last;
      }
    }
    return out;
  }
  if (m.channels() != 1 || m.depth() != CV_8U)
    throw Error(ErrorKind::Input, path, "expected an 8-bit single-channel id image");
  if (!m.isContinuous()) m = m.clone();
  return ids_to_classes(m.ptr<std::uint8_t>(), m.cols, m.rows, path);
}

std::vector<std::int32_t> GroundTruth::ids_to_classes(const std::uint8_t* ids, int width, int height,
                                                      const std::string& path) const {
  std::vector<std::int32_t> out(static_cast<std::size_t>(width) * height);
  for (int y = 0; y < height; ++y) {
    const std::uint8_t* r = ids + static_cast<std::size_t>(y) * width;
    for (int x = 0; x < width; ++x) {
      const std::int32_t c = id_to_class_[r[x]];
      if (c == -2)
        throw Error(ErrorKind::Input, path, "unknown class id " + std::to_string(r[x]) + " at x=" + std::to_string(x) +
                                                " y=" + std::to_string(y));
      out[static_cast<std::size_t>(y) * width + x] = c;
    }
  }
  return out;
}

std::string find_ground_truth(GtFormat format, const std::string& input, const std::string& name,
                              const std::string& gt_dir) {
  std::error_code ec;
  if (!gt_dir.empty()) {
    // Index gt_dir once per folder: stem -> path.
    static std::mutex mu;
    static std::map<std::string, std::map<std::string, std::string>> cache;
    std::lock_guard<std::mutex> lock(mu);
    auto& index = cache[gt_dir];
    if (index.empty()) {
      walk_files(gt_dir, [&](const std::string& f) { index.emplace(fs::path(f).stem().string(), f); });
    }
    const std::string stem = fs::path(input.substr(0, input.find('#'))).stem().string();
    for (const std::string& key : {stem, name}) {
      auto f = index.find(key);
      if (f != index.end()) return f->second;
    }
    return "";
  }
  const fs::path in(input);
  const fs::path dir = in.parent_path();
  const std::string file = in.filename().string();
  const std::string png = in.stem().string() + ".png";
  std::vector<fs::path> cands;
  switch (format) {
    case GtFormat::CamVid:
      cands.push_back(dir.parent_path() / (dir.filename().string() + "annot") / file);
      break;
    case GtFormat::Rugd: {
      cands.push_back(dir.parent_path() / "annotations" / png);
      // Release layout: RUGD_frames-with-annotations/<seq>/<f> -> RUGD_annotations/<seq>/<f>
      const fs::path root = dir.parent_path();
      cands.push_back(root.parent_path() / "RUGD_annotations" / dir.filename() / png);
      break;
    }
    case GtFormat::Rellis:
      cands.push_back(dir.parent_path() / "pylon_camera_node_label_id" / png);
      break;
    case GtFormat::Ycor:  // yamaha_v0/<split>/iidNNNNNN/{rgb.jpg,labels.png}
      cands.push_back(dir / "labels.png");
      break;
    case GtFormat::Auto:
      for (GtFormat f : kKnownLayouts) {
        std::string g = find_ground_truth(f, input, name, "");
        if (!g.empty()) return g;
      }
      return "";
    default:
      break;
  }
  for (const auto& c : cands)
    if (fs::is_regular_file(c, ec)) return c.string();
  return "";
}

GtFormat detect_gt_format(const std::string& input) {
  for (GtFormat f : kKnownLayouts)
    if (!find_ground_truth(f, input, "", "").empty()) return f;
  return GtFormat::Auto;
}

}  // namespace frontier_seg

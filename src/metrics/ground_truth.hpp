#pragma once
// Ground-truth readers for the dataset layouts users have, and pairing of frames with their
// annotation files. Used only for scoring.
#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace frontier_seg {

/// Auto: the layout is recognised from the frame paths (see detect_gt_format); with --gt DIR it
/// means camvid, the long-standing default.
enum class GtFormat { Auto, CamVid, Rugd, Rellis, Ycor, Ids, Color };

/// Parses "auto|camvid|rugd|rellis|ycor|ids|color"; throws Error(InvalidArgument).
GtFormat parse_gt_format(const std::string& s);
const char* format_name(GtFormat f);

struct ColormapEntry {
  int id = 0;
  std::string name;
  std::array<int, 3> rgb{};
};
/// Reads lines "id name R G B" ('#' comments and blank lines allowed). Throws Error(Input) naming
/// the file and line.
std::vector<ColormapEntry> read_colormap(const std::string& path);
std::vector<ColormapEntry> parse_colormap(const std::string& text, const std::string& path);

/// Decodes annotation files into dense class indices [0, C) with -1 for void.
class GroundTruth {
 public:
  /// `colormap` may be empty for camvid (built-in classes) and for rugd/rellis/ycor when the file
  /// can be found beside the data (searched upwards from `first_gt`); without it RUGD, RELLIS-3D
  /// and YCOR (labels in the release's palette) take the release's ontology. `void_id` is used by
  /// ids (-1: none).
  GroundTruth(GtFormat format, const std::string& colormap, int void_id, const std::string& first_gt);
  const std::vector<std::string>& class_names() const { return names_; }
  /// Reads one annotation; throws Error(Input) naming the file for unknown ids or colours.
  std::vector<std::int32_t> read(const std::string& path, int& width, int& height) const;
  GtFormat format() const { return format_; }
  /// Where the class names came from: the colormap / ontology file read, "built-in YCOR", "built-in
  /// RUGD" or "built-in RELLIS-3D" (a copy of the data without its ontology file), or "" (CamVid's
  /// and ids' built-in classes).
  const std::string& ontology() const { return ontology_; }
  /// The colour used to draw class index c (from the colormap, or the palette).
  std::array<int, 3> class_rgb(int c) const;

 private:
  std::vector<std::int32_t> ids_to_classes(const std::uint8_t* ids, int width, int height, const std::string& path) const;
  GtFormat format_;
  std::vector<std::string> names_;
  std::vector<std::array<int, 3>> rgb_;
  std::array<std::int32_t, 256> id_to_class_{};  // for id formats; -1 void, -2 unknown
  std::map<std::uint32_t, std::int32_t> colour_to_class_;
  std::string ontology_;
};

/// The annotation of `input` (a frame path as recorded in run.json) for known layouts, or, with
/// gt_dir, the file in gt_dir (searched recursively) whose stem equals the input's or `name`'s.
/// Returns "" when none exists.
std::string find_ground_truth(GtFormat format, const std::string& input, const std::string& name,
                              const std::string& gt_dir);

/// The known layout whose annotation of `input` exists on disk (CamVid, YCOR, RUGD, RELLIS-3D, in
/// that order), or Auto when none matches.
GtFormat detect_gt_format(const std::string& input);

}  // namespace frontier_seg

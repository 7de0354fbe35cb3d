#include "io/bag/bag_source.hpp"

#include <algorithm>
#include <cctype>
#include <filesystem>

#include "frontier_seg/error.hpp"
#include "io/bag/bag_reader.hpp"
#include "io/bag/ros_image.hpp"

namespace fs = std::filesystem;

namespace frontier_seg {

namespace {

using namespace bag;

ImageMsg decode(const TopicInfo& t, const BagMessage& m, const std::string& what) {
  const ImageKind k = image_kind(t.type);
  if (t.encoding == "ros1") return decode_ros1(k, m.data, m.size, what);
  if (t.encoding == "cdr" || t.encoding.empty()) return decode_cdr(k, m.data, m.size, what);
  throw Error(ErrorKind::Input, what, "message encoding '" + t.encoding + "' is not supported (expected cdr or ros1)");
}

std::string image_topic_list(const std::vector<TopicInfo>& ts) {
  std::string s;
  for (const auto& t : ts)
    if (image_kind(t.type) != ImageKind::None) s += "\n  " + t.name + " (" + t.type + ", " + std::to_string(t.count) + " messages)";
  return s;
}

class BagSource : public FrameSource {
 public:
  BagSource(const std::string& path, const std::string& topic, int stride) : path_(path), stride_(stride) {
    reader_ = open_bag(path);
    const std::vector<TopicInfo> ts = reader_->topics();
    if (topic.empty()) {
      std::vector<const TopicInfo*> images;
      for (const auto& t : ts)
        if (image_kind(t.type) != ImageKind::None) images.push_back(&t);
      if (images.empty()) throw Error(ErrorKind::Input, path, "the bag has no image topic (sensor_msgs/Image or CompressedImage)");
      if (images.size() > 1)
        throw Error(ErrorKind::InvalidArgument, path, "the bag has several image topics; choose one with --topic:" + image_topic_list(ts));
      topic_ = *images[0];
    } else {
      // "camera/image_raw" names "/camera/image_raw" too (ROS 1 and 2 topics are absolute).
      auto bare = [](const std::string& n) { return n.empty() || n[0] != '/' ? n : n.substr(1); };
      auto it = std::find_if(ts.begin(), ts.end(), [&](const TopicInfo& t) { return t.name == topic; });
      if (it == ts.end())
        it = std::find_if(ts.begin(), ts.end(), [&](const TopicInfo& t) { return bare(t.name) == bare(topic); });
      if (it == ts.end()) {
        std::string all;
        for (const auto& t : ts) all += "\n  " + t.name + " (" + t.type + ")";
        throw Error(ErrorKind::Input, path, "topic " + topic + " not found; the bag has:" + (all.empty() ? std::string(" no topics") : all));
      }
      if (image_kind(it->type) == ImageKind::None)
        throw Error(ErrorKind::Input, path, "topic " + topic + " is of type " + it->type +
                                                ", not an image (sensor_msgs/Image or sensor_msgs/CompressedImage)");
      topic_ = *it;
    }
    reader_->select(topic_.name);
    hint_ = static_cast<std::size_t>((topic_.count + stride - 1) / stride);
    stem_ = topic_.name;
    for (char& c : stem_)
      if (!std::isalnum(static_cast<unsigned char>(c)) && c != '-') c = '_';
    while (!stem_.empty() && stem_[0] == '_') stem_.erase(0, 1);
    if (stem_.empty()) stem_ = "image";
  }
  bool next(cv::Mat& bgr, FrameRef& ref) override {
    BagMessage m;
    if (!advance(m, ref)) return false;
    const std::string what = ref.input;
    const std::string where = "topic " + topic_.name + ", message " + std::to_string(ref.message_index);
    try {
      ImageMsg im = decode(topic_, m, what);
      bgr = to_bgr(im, what);
      ref.frame_id = im.frame_id;
      ref.stamp_ns = im.stamp_ns != 0 ? im.stamp_ns : static_cast<std::int64_t>(m.log_time);
    } catch (const Error& e) {
      throw Error(ErrorKind::Input, e.file(), where + ": " + e.problem());
    }
    return true;
  }
  bool skip(FrameRef& ref) override {
    BagMessage m;
    return advance(m, ref);
  }
  std::size_t size_hint() const override { return hint_; }
  bool seek(std::size_t i) override {
    if (!reader_->seekable() || i > hint_) return false;
    const std::uint64_t want = static_cast<std::uint64_t>(i) * static_cast<std::uint64_t>(stride_);
    std::uint64_t got = 0;
    try {
      reader_->select(topic_.name);
      got = reader_->skip(want);
    } catch (const Error& e) {
      throw Error(ErrorKind::Input, e.file(), "topic " + topic_.name + ", moving to message " + std::to_string(want) + ": " + e.problem());
    }
    msg_ = static_cast<std::size_t>(got);
    index_ = (msg_ + static_cast<std::size_t>(stride_) - 1) / static_cast<std::size_t>(stride_);
    return true;
  }

 private:
  bool advance(BagMessage& m, FrameRef& ref) {
    for (;;) {
      try {
        if (!reader_->next(m)) return false;
      } catch (const Error& e) {
        throw Error(ErrorKind::Input, e.file(), "topic " + topic_.name + ", reading message " + std::to_string(msg_) + ": " + e.problem());
      }
      const std::size_t k = msg_++;
      if (k % static_cast<std::size_t>(stride_) != 0) continue;
      ref.index = index_++;
      ref.message_index = static_cast<std::int64_t>(k);
      ref.topic = topic_.name;
      ref.log_time_ns = static_cast<std::int64_t>(m.log_time);
      ref.stamp_ns = static_cast<std::int64_t>(m.log_time);
      ref.frame_id.clear();
      ref.input = path_ + "#" + topic_.name + "#" + std::to_string(k);
      char buf[32];
      std::snprintf(buf, sizeof buf, "_%06zu", k);
      ref.name = stem_ + buf;
      return true;
    }
  }
  std::string path_;
  int stride_;
  std::unique_ptr<BagReader> reader_;
  TopicInfo topic_;
  std::size_t msg_ = 0, index_ = 0, hint_ = 0;
  std::string stem_;
};

}  // namespace

std::unique_ptr<FrameSource> open_bag_source(const std::string& path, const std::string& topic, int stride) {
  return std::make_unique<BagSource>(path, topic, stride);
}

std::vector<BagTopicRow> bag_topics(const std::string& path, std::string* format) {
  auto reader = open_bag(path);
  if (format) *format = reader->format();
  std::vector<BagTopicRow> rows;
  for (const TopicInfo& t : reader->topics()) {
    BagTopicRow r;
    r.name = t.name;
    r.type = t.type;
    r.count = t.count;
    r.image = image_kind(t.type) != ImageKind::None;
    if (r.image && t.count > 0) {
      // A first message that cannot be read (corrupt chunk, bad message) is shown, not fatal:
      // info lists the topics the index names whatever their data.
      try {
        reader->select(t.name);
        BagMessage m;
        if (reader->next(m)) {
          const ImageMsg im = decode(t, m, path);
          r.encoding = im.encoding;
          const cv::Size s = image_size(im);
          r.width = s.width;
          r.height = s.height;
        }
      } catch (const Error& e) {
        r.encoding = "(unreadable: " + e.problem() + ")";
      }
    }
    rows.push_back(r);
  }
  return rows;
}

}  // namespace frontier_seg

#include "io/bag/bag_reader.hpp"

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "io/atomic_file.hpp"

namespace fs = std::filesystem;

namespace frontier_seg::bag {

void merge_topic(std::vector<TopicInfo>& topics, const TopicInfo& t) {
  auto it = std::find_if(topics.begin(), topics.end(), [&](const TopicInfo& a) { return a.name == t.name; });
  if (it == topics.end()) topics.push_back(t);
  else it->count += t.count;
}

void ChunkMerger::reset(std::vector<Chunk> chunks) {
  chunks_ = std::move(chunks);
  std::stable_sort(chunks_.begin(), chunks_.end(), [](const Chunk& a, const Chunk& b) { return a.start_time < b.start_time; });
  next_chunk_ = 0;
  loaded_.clear();
  loaded_.resize(chunks_.size());
}

bool ChunkMerger::next(BagMessage& m) {
  for (;;) {
    // The earliest pending message over the loaded chunks (few: only overlapping ones stay).
    std::size_t best = chunks_.size();
    for (std::size_t i = 0; i < next_chunk_; ++i) {
      const Loaded& l = loaded_[i];
      if (l.pos >= l.msgs.size()) continue;
      if (best == chunks_.size() || l.msgs[l.pos].log_time < loaded_[best].msgs[loaded_[best].pos].log_time) best = i;
    }
    if (next_chunk_ < chunks_.size() &&
        (best == chunks_.size() || chunks_[next_chunk_].start_time <= loaded_[best].msgs[loaded_[best].pos].log_time)) {
      // Counted as loaded before loading: a corrupt chunk throws once, then reading goes on
      // with the next one (--skip-bad).
      const std::size_t i = next_chunk_++;
      auto load = std::move(chunks_[i].load);
      chunks_[i].load = nullptr;
      Loaded& l = loaded_[i];
      l.msgs = load();
      std::stable_sort(l.msgs.begin(), l.msgs.end(), [](const BagMessage& a, const BagMessage& b) { return a.log_time < b.log_time; });
      continue;
    }
    if (best == chunks_.size()) return false;
    Loaded& l = loaded_[best];
    m = std::move(l.msgs[l.pos++]);
    if (l.pos == l.msgs.size()) l.msgs = {};  // release the chunk
    return true;
  }
}

std::uint64_t BagReader::skip(std::uint64_t n) {
  std::uint64_t done = 0;
  BagMessage m;
  while (done < n && next(m)) ++done;
  return done;
}

std::uint64_t ChunkMerger::skip(std::uint64_t n) {
  std::uint64_t done = 0;
  while (done < n) {
    bool pending = false;
    for (std::size_t i = 0; i < next_chunk_ && !pending; ++i) pending = loaded_[i].pos < loaded_[i].msgs.size();
    if (!pending && next_chunk_ < chunks_.size()) {
      Chunk& c = chunks_[next_chunk_];
      const bool alone = next_chunk_ + 1 == chunks_.size() || c.end_time < chunks_[next_chunk_ + 1].start_time;
      const std::int64_t k = alone && c.count ? c.count() : -1;
      if (k >= 0 && done + static_cast<std::uint64_t>(k) <= n) {
        c.load = nullptr;
        ++next_chunk_;
        done += static_cast<std::uint64_t>(k);
        continue;
      }
    }
    BagMessage m;
    if (!next(m)) break;
    ++done;
  }
  return done;
}

namespace {

std::string lower_ext(const std::string& path) {
  std::string e = fs::path(path).extension().string();
  for (char& c : e) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return e;
}

// A rosbag2 split bag: its files in metadata.yaml's order, read one after the other.
class FolderBag : public BagReader {
 public:
  FolderBag(std::string dir, std::vector<std::string> files) : dir_(std::move(dir)) {
    for (const auto& f : files) parts_.push_back(open_bag(f));
  }
  std::vector<TopicInfo> topics() override {
    std::vector<TopicInfo> all;
    for (auto& p : parts_)
      for (const TopicInfo& t : p->topics()) merge_topic(all, t);
    return all;
  }
  void select(const std::string& topic) override {
    topic_ = topic;
    part_ = 0;
    if (!parts_.empty()) parts_[0]->select(topic);
  }
  bool next(BagMessage& m) override {
    while (part_ < parts_.size()) {
      if (parts_[part_]->next(m)) return true;
      if (++part_ < parts_.size()) parts_[part_]->select(topic_);
    }
    return false;
  }
  std::uint64_t skip(std::uint64_t n) override {
    std::uint64_t done = 0;
    while (part_ < parts_.size()) {
      done += parts_[part_]->skip(n - done);
      if (done == n) break;
      if (++part_ < parts_.size()) parts_[part_]->select(topic_);
    }
    return done;
  }
  bool seekable() const override {
    return std::all_of(parts_.begin(), parts_.end(), [](const auto& p) { return p->seekable(); });
  }
  std::string format() const override { return parts_.empty() ? "rosbag2" : "rosbag2 (" + parts_[0]->format() + ")"; }

 private:
  std::string dir_, topic_;
  std::vector<std::unique_ptr<BagReader>> parts_;
  std::size_t part_ = 0;
};

std::string trim(std::string s) {
  const auto a = s.find_first_not_of(" \t\r");
  if (a == std::string::npos) return "";
  const auto b = s.find_last_not_of(" \t\r");
  s = s.substr(a, b - a + 1);
  if (s.size() >= 2 && (s.front() == '"' || s.front() == '\'') && s.back() == s.front()) s = s.substr(1, s.size() - 2);
  return s;
}

// rosbag2's metadata.yaml: only `relative_file_paths` (a block list) matters to us.
std::vector<std::string> split_bag_files(const std::string& dir) {
  const std::string meta = (fs::path(dir) / "metadata.yaml").string();
  std::istringstream in(read_file(meta));
  std::vector<std::string> files;
  std::string line;
  bool in_list = false;
  std::size_t list_indent = 0;
  while (std::getline(in, line)) {
    const std::size_t indent = line.find_first_not_of(' ');
    if (indent == std::string::npos) continue;
    const std::string t = trim(line);
    if (!in_list) {
      if (t.rfind("relative_file_paths:", 0) == 0) {
        const std::string rest = trim(t.substr(20));
        if (rest.size() >= 2 && rest.front() == '[') {  // flow style: [a.db3, b.db3]
          std::stringstream items(rest.substr(1, rest.size() - 2));
          std::string it;
          while (std::getline(items, it, ','))
            if (!trim(it).empty()) files.push_back(trim(it));
          break;
        }
        in_list = true;
        list_indent = indent;
      }
      continue;
    }
    if (t.rfind("- ", 0) == 0 && indent >= list_indent) files.push_back(trim(t.substr(2)));
    else break;
  }
  if (files.empty()) throw Error(ErrorKind::Input, meta, "no relative_file_paths listed (not a rosbag2 metadata.yaml?)");
  std::vector<std::string> out;
  for (const auto& f : files) {
    const std::string p = (fs::path(dir) / f).string();
    const std::string e = lower_ext(p);
    if (e == ".zstd")
      throw Error(ErrorKind::Input, p, "file-compressed rosbag2 parts are not supported; decompress them with 'ros2 bag convert' first");
    std::error_code ec;
    if (!fs::is_regular_file(p, ec)) throw Error(ErrorKind::Input, meta, "lists " + f + ", which does not exist in " + dir);
    out.push_back(p);
  }
  return out;
}

}  // namespace

bool is_bag_path(const std::string& path) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) return fs::is_regular_file(fs::path(path) / "metadata.yaml", ec);
  const std::string e = lower_ext(path);
  return e == ".bag" || e == ".mcap" || e == ".db3";
}

std::unique_ptr<BagReader> open_bag(const std::string& path) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) return std::make_unique<FolderBag>(path, split_bag_files(path));
  const std::string e = lower_ext(path);
  if (e == ".db3") return open_db3(path);
  auto src = open_file_source(path);
  std::uint8_t magic[8] = {0};
  const std::size_t n = static_cast<std::size_t>(std::min<std::uint64_t>(8, src->size()));
  src->read(0, n, magic);
  if (n >= 5 && std::string(reinterpret_cast<char*>(magic), 5) == "#ROSB") return open_ros1(std::move(src));
  if (n >= 2 && magic[0] == 0x89 && magic[1] == 'M') return open_mcap(std::move(src));
  if (e == ".bag") return open_ros1(std::move(src));  // reports the bad magic
  return open_mcap(std::move(src));
}

}  // namespace frontier_seg::bag

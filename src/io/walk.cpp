#include "io/walk.hpp"

#include <algorithm>
#include <filesystem>
#include <set>
#include <vector>

namespace fs = std::filesystem;

namespace frontier_seg {

namespace {
// Entries in name order, so that which path reaches a folder linked twice (and which file wins where
// a caller keeps the first of equal names) does not depend on the file system's listing order.
void walk(const fs::path& dir, std::set<fs::path>& entered, const std::function<void(const std::string&)>& visit) {
  std::error_code ec;
  std::vector<fs::path> entries;
  for (fs::directory_iterator it(dir, fs::directory_options::skip_permission_denied, ec), end; !ec && it != end; it.increment(ec))
    entries.push_back(it->path());
  std::sort(entries.begin(), entries.end());
  for (const fs::path& p : entries) {
    std::error_code e2;
    if (fs::is_directory(p, e2)) {  // follows links: a linked folder is walked like a real one
      const fs::path real = fs::canonical(p, e2);
      if (!e2 && entered.insert(real).second) walk(p, entered, visit);  // a folder reached again is not
    } else if (fs::is_regular_file(p, e2)) {
      visit(p.string());
    }
  }
}
}  // namespace

void walk_files(const std::string& dir, const std::function<void(const std::string& path)>& visit) {
  std::error_code ec;
  std::set<fs::path> entered{fs::canonical(dir, ec)};
  walk(dir, entered, visit);
}

}  // namespace frontier_seg

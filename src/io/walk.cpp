#include "io/walk.hpp"

#include <filesystem>
#include <set>

namespace fs = std::filesystem;

namespace frontier_seg {

void walk_files(const std::string& dir, const std::function<void(const std::string& path)>& visit) {
  std::error_code ec;
  std::set<fs::path> entered;
  entered.insert(fs::canonical(dir, ec));
  const auto opts = fs::directory_options::skip_permission_denied | fs::directory_options::follow_directory_symlink;
  for (fs::recursive_directory_iterator it(dir, opts, ec), end; !ec && it != end; it.increment(ec)) {
    std::error_code e2;
    if (it->is_directory(e2)) {
      // A folder reached a second time (through a link) is not descended again.
      if (!entered.insert(fs::canonical(it->path(), e2)).second || e2) it.disable_recursion_pending();
    } else if (it->is_regular_file(e2)) {
      visit(it->path().string());
    }
  }
}

}  // namespace frontier_seg

#pragma once

#include <functional>
#include <string>

namespace frontier_seg {

// Calls `visit` with every regular file under `dir` (any depth). Symbolic links to folders are
// followed — datasets are often assembled from links into a shared store — and each real folder is
// entered once, so a link that points back up the tree ends the walk instead of looping. Folders
// that cannot be read are skipped.
void walk_files(const std::string& dir, const std::function<void(const std::string& path)>& visit);

}  // namespace frontier_seg

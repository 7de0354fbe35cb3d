#include "frontier_seg/error.hpp"

namespace frontier_seg {

static std::string compose(const std::string& file, const std::string& problem) {
  return file.empty() ? problem : file + ": " + problem;
}

Error::Error(ErrorKind kind, std::string file, std::string problem)
    : std::runtime_error(compose(file, problem)),
      kind_(kind),
      file_(std::move(file)),
      problem_(std::move(problem)) {}

}  // namespace frontier_seg

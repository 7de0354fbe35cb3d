#pragma once
/// @file error.hpp
/// The one exception type Frontier-Seg throws for user and I/O errors.
#include <stdexcept>
#include <string>

namespace frontier_seg {

/// What kind of failure an Error reports; the CLI maps each kind to an exit code.
enum class ErrorKind {
  InvalidArgument = 2,  ///< a parameter out of range or a bad combination of options
  Input = 3,            ///< an input file is missing, unreadable or malformed
  Output = 4,           ///< an output could not be written (permissions, disk full)
  Weights = 5,          ///< a weights file is missing, corrupt or of another architecture
  Interrupted = 130,    ///< the caller's abort callback asked to stop; cached work can be resumed
};

/// A user-facing error: the file it concerns (may be empty) and what was wrong or expected.
/// Thread safety: immutable after construction.
class Error : public std::runtime_error {
 public:
  Error(ErrorKind kind, std::string file, std::string problem);
  ErrorKind kind() const { return kind_; }
  /// The file the error is about ("" when it is about a parameter).
  const std::string& file() const { return file_; }
  /// The problem, without the file name.
  const std::string& problem() const { return problem_; }

 private:
  ErrorKind kind_;
  std::string file_;
  std::string problem_;
};

}  // namespace frontier_seg

#pragma once
// Errors with a place: every failure on user input names the file and, where it has one, the
// line (or array, or frame) where it happened, so the user can go straight to it.

#include <stdexcept>
#include <string>

namespace fvl {

/// Bad user input: a malformed file, a NaN, an empty track, a checkpoint of another model.
/// `what()` reads "<where>: <message>", e.g. "label_02/0001.txt:17: expected 17 fields, got 9".
class InputError : public std::runtime_error {
 public:
  InputError(std::string where, const std::string& message)
      : std::runtime_error(where.empty() ? message : where + ": " + message),
        where_(std::move(where)) {}
  /// The file (and line or key) at fault; empty when the error has no single place.
  const std::string& where() const { return where_; }

 private:
  std::string where_;
};

/// "path:line", the place format of compilers, which editors and terminals can jump to.
inline std::string at_line(const std::string& path, long line) {
  return path + ":" + std::to_string(line);
}

}  // namespace fvl

#include "fvl/core/paths.hpp"

#include <cstdlib>
#include <optional>
#include <stdexcept>
#include <system_error>

namespace fvl {
namespace fs = std::filesystem;

namespace {
std::optional<fs::path> env_path(const char* name) {
  const char* v = std::getenv(name);
  if (!v || !*v) return std::nullopt;
  return fs::path(v);
}

std::optional<fs::path>& program_override() {
  static std::optional<fs::path> path;
  return path;
}

// The fvl executable: set_program_path()'s, else /proc/self/exe; nothing when neither is known.
std::optional<fs::path> running_program() {
  if (program_override()) return program_override();
  std::error_code ec;
  fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (ec) return std::nullopt;
  return exe;
}

fs::path program_dir() {
  if (const auto exe = running_program()) return exe->parent_path();
  std::error_code ec;
  return fs::current_path(ec);
}

std::optional<fs::path>& data_dir_override() {
  static std::optional<fs::path> dir;
  return dir;
}
}  // namespace

fs::path program_path() {
  if (auto exe = running_program()) return *exe;
  throw std::runtime_error("cannot find the fvl executable (/proc/self/exe)");
}

void set_program_path(const fs::path& fvl) { program_override() = fvl; }

fs::path share_dir() {
  const fs::path bin = program_dir();
  // Installed (<prefix>/bin/fvl), then the build folder (build/fvl, build/tests/test_*).
  const std::vector<fs::path> candidates{bin / ".." / "share" / "fvl", bin / "share" / "fvl"};
  std::error_code ec;
  for (const fs::path& c : candidates)
    if (fs::is_directory(c, ec)) return fs::weakly_canonical(c, ec);
  return candidates.front().lexically_normal();
}

fs::path models_dir() { return env_path("FVL_MODELS_DIR").value_or(share_dir() / "models"); }

fs::path default_detector_model() { return models_dir() / "yolox-nano" / "yolox_nano.onnx"; }

fs::path data_dir() {
  if (data_dir_override()) return *data_dir_override();
  return env_path("FVL_DATA_DIR").value_or(fs::path());
}

void set_data_dir(const fs::path& dir) { data_dir_override() = dir; }

std::string missing_data_hint(const fs::path& what) {
  const fs::path dir = data_dir();
  if (dir.empty())
    return "no data folder is set: download the KITTI parts docs/DATA.md lists and give their folder as "
           "`data_dir=DIR` or FVL_DATA_DIR=DIR (needs " + what.string() + ")";
  return what.string() + " is not in the data folder " + dir.string() +
         " (`data_dir` or FVL_DATA_DIR): docs/DATA.md says which KITTI part holds it and how to lay it out";
}

}  // namespace fvl

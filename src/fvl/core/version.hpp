#pragma once
// Which fvl made a file: the release (the project version of CMakeLists.txt, CHANGELOG.md) and the
// git commit of the source tree the binary was built from. Every JSON result and checkpoint fvl
// writes records both (stamp_build), so a figure can be traced to the code that produced it.

#include <filesystem>
#include <string>

#include <nlohmann/json_fwd.hpp>

namespace fvl {

struct BuildInfo {
  std::string version;  ///< "0.5.0"
  /// The full commit hash, "-dirty" appended when tracked files differed from it at build time;
  /// "unknown" when the tree was not a git checkout.
  std::string commit;
};
const BuildInfo& build_info();

/// "fvl 0.5.0 (commit 0123456789ab)", what `fvl --version` prints.
std::string version_line();

/// Adds "fvl_version" and "fvl_commit" to a JSON object (a result file, a checkpoint header).
void stamp_build(nlohmann::json& record);

/// Writes a JSON result (eval, bench, stats, a run's config.json, ...): `record` stamped with the
/// build, indented, atomically (core/io.hpp's write_file_atomic).
void write_result_json(const std::filesystem::path& file, nlohmann::json record);

}  // namespace fvl

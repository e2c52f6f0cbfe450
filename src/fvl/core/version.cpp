#include "fvl/core/version.hpp"

#include <nlohmann/json.hpp>

#include "fvl/core/io.hpp"

// FVL_GIT_COMMIT, written at build time into the build folder (cmake/build_commit.cmake); only
// this file sees it, so a new commit recompiles one file.
#include "fvl_build_commit.h"

namespace fvl {

const BuildInfo& build_info() {
  static const BuildInfo info{FVL_VERSION, FVL_GIT_COMMIT};
  return info;
}

std::string version_line() {
  const BuildInfo& b = build_info();
  // 12 hex digits name a commit unambiguously in any repository of this size; keep "-dirty".
  const std::string commit = b.commit.size() >= 40 ? b.commit.substr(0, 12) + b.commit.substr(40) : b.commit;
  return "fvl " + b.version + " (commit " + commit + ")";
}

void stamp_build(nlohmann::json& record) {
  record["fvl_version"] = build_info().version;
  record["fvl_commit"] = build_info().commit;
}

void write_result_json(const std::filesystem::path& file, nlohmann::json record) {
  stamp_build(record);
  write_file_atomic(file, record.dump(2) + "\n");
}

}  // namespace fvl

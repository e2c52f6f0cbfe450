#pragma once
// Files that are either whole or absent: a crash or an error never leaves a half-written file
// that a later run would load.

#include <filesystem>
#include <string>
#include <string_view>

namespace fvl {

/// Writes `bytes` to `path` through a temporary file in the same folder, flushed to disk and then
/// renamed over `path`. On any failure `path` keeps its previous content and the temporary is
/// removed. Creates missing parent folders.
void write_file_atomic(const std::filesystem::path& path, std::string_view bytes);

/// Reads a whole file; throws InputError naming the file when it cannot be read.
std::string read_file(const std::filesystem::path& path);

/// A temporary path beside `path` (same folder, so a rename onto `path` is atomic):
/// ".fvl-tmp-<host>-<pid>-<n>-<file name>", so remove_stale_temp_files() can tell the temporaries
/// of processes that died from those of processes still writing.
std::filesystem::path temp_path_beside(const std::filesystem::path& path);

/// Removes, in `dir` and its subfolders, the temporary files (and folders) that processes of this
/// host no longer running left: what a killed run leaves behind. Returns how many it removed.
std::size_t remove_stale_temp_files(const std::filesystem::path& dir);

/// Commits a file written at `temp` by flushing it and renaming it over `path`.
void commit_file(const std::filesystem::path& temp, const std::filesystem::path& path);

}  // namespace fvl

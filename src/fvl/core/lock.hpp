#pragma once
// One writer per output folder: two `fvl simulate --out X` (or extract, train, predict, demo) at
// once would interleave their files, so the second refuses, naming the first one's pid.
//
// The lock is an advisory flock(2) on DIR/.fvl-lock, held for the command's lifetime: the kernel
// releases it when the process dies, so a killed run never blocks its own re-run (no stale lock
// to delete by hand). A shard of a store several processes write at once (`--shard I/N`) holds
// the folder's lock shared, and DIR/.fvl-lock.<part> exclusively: shards run side by side, the
// same shard twice does not, and a whole-folder run excludes them all.

#include <filesystem>
#include <string>

namespace fvl {

class OutputLock {
 public:
  /// Locks `dir` (created when missing) for this process, or one `part` of it (a shard's tag,
  /// e.g. "shard-0-of-4"). Throws InputError naming `dir`, the lock file and the holder's pid
  /// and command when another process holds it.
  explicit OutputLock(const std::filesystem::path& dir, const std::string& part = "");
  ~OutputLock();
  OutputLock(const OutputLock&) = delete;
  OutputLock& operator=(const OutputLock&) = delete;

 private:
  std::filesystem::path folder_file_, part_file_;
  int folder_fd_ = -1, part_fd_ = -1;
};

}  // namespace fvl

#include "fvl/core/lock.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>

#include "fvl/core/error.hpp"

namespace fvl {
namespace fs = std::filesystem;

namespace {

// "pid 123: fvl simulate --out x", what a holder writes into its lock file.
std::string self_description() {
  std::ifstream in("/proc/self/cmdline", std::ios::binary);
  std::string cmd((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  while (!cmd.empty() && cmd.back() == '\0') cmd.pop_back();
  for (char& c : cmd)
    if (c == '\0') c = ' ';
  return fmt::format("pid {}: {}\n", ::getpid(), cmd);
}

std::string holder_of(const fs::path& file) {
  std::ifstream in(file);
  std::string line;
  std::getline(in, line);
  return line.empty() ? "another process" : line;
}

// Opens and locks `file`; -1 when another process holds it. A holder unlinks the file when it
// lets go (the destructor), so a file locked after its unlink is not the live one: retry.
int lock_file(const fs::path& file, int operation) {
  for (;;) {
    const int fd = ::open(file.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd < 0) throw InputError(file.string(), std::string("cannot create the lock file: ") + std::strerror(errno));
    if (::flock(fd, operation | LOCK_NB) != 0) {
      const int e = errno;
      ::close(fd);
      if (e == EWOULDBLOCK) return -1;
      throw InputError(file.string(), std::string("cannot lock: ") + std::strerror(e));
    }
    struct stat held {}, now {};
    if (::fstat(fd, &held) == 0 && ::stat(file.c_str(), &now) == 0 && held.st_ino == now.st_ino &&
        held.st_dev == now.st_dev)
      return fd;
    ::close(fd);
  }
}

void describe_self(int fd) {
  const std::string me = self_description();
  // Only words for another process's error message: a failure here is no reason to stop.
  if (::ftruncate(fd, 0) != 0) return;
  [[maybe_unused]] const ssize_t n = ::pwrite(fd, me.data(), me.size(), 0);
}

// Lets go of `fd`, removing the file when no one else holds it.
void release(int fd, const fs::path& file) {
  if (fd < 0) return;
  if (::flock(fd, LOCK_EX | LOCK_NB) == 0) {
    std::error_code ec;
    fs::remove(file, ec);
  }
  ::close(fd);
}

}  // namespace

OutputLock::OutputLock(const fs::path& dir, const std::string& part) {
  if (fs::exists(dir) && !fs::is_directory(dir)) throw InputError(dir.string(), "is a file: the output must be a folder");
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw InputError(dir.string(), "cannot create the output folder: " + ec.message());
  folder_file_ = dir / ".fvl-lock";
  const auto busy = [&](const fs::path& file, const std::string& who) {
    return InputError(dir.string(), fmt::format("is being written by another fvl process ({}; lock {}); wait for it to "
                                                "end or give another output folder",
                                                who, file.string()));
  };
  folder_fd_ = lock_file(folder_file_, part.empty() ? LOCK_EX : LOCK_SH);
  if (folder_fd_ < 0) {
    std::string who = holder_of(folder_file_);
    if (!part.empty()) who += " writes the whole folder";
    else {
      // Shards hold it shared: name one of them.
      for (const auto& e : fs::directory_iterator(dir))
        if (e.path().filename().string().starts_with(".fvl-lock.")) {
          who = holder_of(e.path()) + ", a shard";
          break;
        }
    }
    throw busy(folder_file_, who);
  }
  if (part.empty()) {
    describe_self(folder_fd_);
    return;
  }
  part_file_ = dir / (".fvl-lock." + part);
  part_fd_ = lock_file(part_file_, LOCK_EX);
  if (part_fd_ < 0) {
    const std::string who = holder_of(part_file_);
    ::close(folder_fd_);  // shared: closing cannot disturb the other holders
    folder_fd_ = -1;
    throw busy(part_file_, who + ", the same " + part);
  }
  describe_self(part_fd_);
}

OutputLock::~OutputLock() {
  release(part_fd_, part_file_);
  release(folder_fd_, folder_file_);
}

}  // namespace fvl

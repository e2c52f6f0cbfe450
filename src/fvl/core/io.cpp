#include "fvl/core/io.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <vector>

#include "fvl/core/error.hpp"
#include "fvl/core/stop.hpp"

namespace fvl {
namespace fs = std::filesystem;

namespace {
constexpr std::string_view kTempPrefix = ".fvl-tmp-";

const std::string& host_name() {
  static const std::string name = [] {
    char buf[256] = {};
    if (::gethostname(buf, sizeof buf - 1) != 0 || !buf[0]) return std::string("host");
    std::string s(buf);
    std::replace(s.begin(), s.end(), '-', '_');  // '-' separates the fields of the name
    return s;
  }();
  return name;
}

}  // namespace

fs::path temp_path_beside(const fs::path& path) {
  static std::atomic<unsigned> counter{0};
  return path.parent_path() / fmt::format("{}{}-{}-{}-{}", kTempPrefix, host_name(), ::getpid(), counter++,
                                          path.filename().string());
}

std::size_t remove_stale_temp_files(const fs::path& dir) {
  const std::string mine = std::string(kTempPrefix) + host_name() + "-";
  std::vector<fs::path> stale;
  std::error_code ec;
  for (auto it = fs::recursive_directory_iterator(dir, fs::directory_options::skip_permission_denied, ec);
       !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (!name.starts_with(mine)) continue;
    const long pid = std::strtol(name.c_str() + mine.size(), nullptr, 10);
    if (pid <= 0) continue;
    // kill(pid, 0) fails with ESRCH only when no such process exists: anything else is alive.
    if (pid != ::getpid() && ::kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH) {
      stale.push_back(it->path());
      if (it->is_directory(ec)) it.disable_recursion_pending();
    }
  }
  std::size_t removed = 0;
  for (const fs::path& p : stale) removed += fs::remove_all(p, ec) > 0;
  return removed;
}

namespace {
void fsync_path(const fs::path& path, int flags) {
  int fd = ::open(path.c_str(), flags);
  if (fd < 0) return;  // best effort: some file systems cannot open folders
  ::fsync(fd);
  ::close(fd);
}
}  // namespace

void commit_file(const fs::path& temp, const fs::path& path) {
  fsync_path(temp, O_RDONLY);
  kill_point("commit " + path.filename().string());  // the worst moment for a crash (tests)
  std::error_code ec;
  fs::rename(temp, path, ec);
  if (ec) {
    fs::remove(temp, ec);
    throw InputError(path.string(), "cannot rename the temporary file into place: " + ec.message());
  }
  fsync_path(path.parent_path().empty() ? fs::path(".") : path.parent_path(), O_RDONLY | O_DIRECTORY);
}

void write_file_atomic(const fs::path& path, std::string_view bytes) {
  if (!path.parent_path().empty()) fs::create_directories(path.parent_path());
  const fs::path temp = temp_path_beside(path);
  // POSIX calls rather than a stream: a full disk or a file-size limit (EFBIG with SIGXFSZ
  // ignored) then comes back as its own errno, which the message names.
  const int fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw InputError(path.string(), std::string("cannot write: ") + std::strerror(errno));
  const auto fail = [&](const char* what) {
    const int e = errno;
    ::close(fd);
    std::error_code ec;
    fs::remove(temp, ec);
    throw InputError(path.string(), fmt::format("{} ({} bytes): {}; the previous file, if any, is kept", what,
                                                bytes.size(), std::strerror(e)));
  };
  for (std::size_t done = 0; done < bytes.size();) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) fail("write failed");
    done += static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0 && errno != EINVAL) fail("write failed at flush");
  if (::close(fd) != 0) {
    const int e = errno;
    std::error_code ec;
    fs::remove(temp, ec);
    throw InputError(path.string(), std::string("write failed at close: ") + std::strerror(e));
  }
  commit_file(temp, path);
}

std::string read_file(const fs::path& path) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) throw InputError(path.string(), "is a folder, where a file was expected");
  if (!fs::exists(path, ec)) throw InputError(path.string(), "no such file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path.string(), "cannot open for reading");
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) throw InputError(path.string(), "read failed");
  return ss.str();
}

}  // namespace fvl

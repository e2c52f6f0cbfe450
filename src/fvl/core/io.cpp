#include "fvl/core/io.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include "fvl/core/error.hpp"

namespace fvl {
namespace fs = std::filesystem;

fs::path temp_path_beside(const fs::path& path) {
  static std::atomic<unsigned> counter{0};
  return path.parent_path() / (".tmp-" + path.filename().string() + "-" + std::to_string(::getpid()) +
                               "-" + std::to_string(counter++));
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
  {
    std::ofstream out(temp, std::ios::binary | std::ios::trunc);
    if (!out) throw InputError(path.string(), std::string("cannot write: ") + std::strerror(errno));
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    out.flush();
    if (!out) {
      out.close();
      std::error_code ec;
      fs::remove(temp, ec);
      throw InputError(path.string(), "write failed (disk full?)");
    }
  }
  commit_file(temp, path);
}

std::string read_file(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path.string(), "cannot open for reading");
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) throw InputError(path.string(), "read failed");
  return ss.str();
}

}  // namespace fvl

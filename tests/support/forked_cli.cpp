// run_cli() without a new process image per command: every fvl process pays libtorch's and
// OpenCV's start-up (some 290 shared libraries, 0.6 s of a core), and the tests start hundreds.
// A zygote, forked from the test program before its first test (one thread, no torch work done
// yet, so forking it is safe), forks once per command; the child takes the caller's folder and
// environment, writes its output to a file and calls fvl::cli::run: a process of its own with
// fvl's exit status, as the binary would be. FVL_TEST_CLI=exec (the sanitizer runs set it) starts
// the binary instead.
#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>
#include <wordexp.h>

#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <mutex>
#include <optional>
#include <sstream>
#include <stdexcept>

#include "fvl/core/paths.hpp"
#include "support/test_support.hpp"

extern "C" char** environ;

namespace fvl::test {
namespace fs = std::filesystem;

namespace {
CliMain g_cli = nullptr;

bool write_all(int fd, const void* data, std::size_t n) {
  const char* p = static_cast<const char*>(data);
  while (n > 0) {
    const ssize_t w = ::write(fd, p, n);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) return false;
    p += w;
    n -= static_cast<std::size_t>(w);
  }
  return true;
}

bool read_all(int fd, void* data, std::size_t n) {
  char* p = static_cast<char*>(data);
  while (n > 0) {
    const ssize_t r = ::read(fd, p, n);
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) return false;
    p += r;
    n -= static_cast<std::size_t>(r);
  }
  return true;
}

bool send_strings(int fd, const std::vector<std::string>& strings) {
  const auto count = static_cast<uint32_t>(strings.size());
  if (!write_all(fd, &count, sizeof count)) return false;
  for (const std::string& s : strings) {
    const auto size = static_cast<uint32_t>(s.size());
    if (!write_all(fd, &size, sizeof size) || !write_all(fd, s.data(), s.size())) return false;
  }
  return true;
}

std::optional<std::vector<std::string>> receive_strings(int fd) {
  uint32_t count = 0;
  if (!read_all(fd, &count, sizeof count)) return std::nullopt;
  std::vector<std::string> strings(count);
  for (std::string& s : strings) {
    uint32_t size = 0;
    if (!read_all(fd, &size, sizeof size)) return std::nullopt;
    s.resize(size);
    if (!read_all(fd, s.data(), size)) return std::nullopt;
  }
  return strings;
}

/// One command: {folder, output file, argc, argv..., environment...}.
[[noreturn]] void run_command(std::vector<std::string>& request) {
  ::prctl(PR_SET_PDEATHSIG, SIGKILL);
  if (::chdir(request[0].c_str()) != 0) ::_exit(127);
  const int out = ::open(request[1].c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
  if (out < 0) ::_exit(127);
  ::dup2(out, 1);
  ::dup2(out, 2);
  ::close(out);
  const std::size_t argc = std::stoul(request[2]);
  std::vector<char*> argv;
  for (std::size_t i = 0; i < argc; ++i) argv.push_back(request[3 + i].data());
  argv.push_back(nullptr);
  ::clearenv();
  for (std::size_t i = 3 + argc; i < request.size(); ++i) ::putenv(request[i].data());
  fvl::set_program_path(request[3]);
  const int status = g_cli(static_cast<int>(argc), argv.data());
  std::cout.flush();
  std::cerr.flush();
  std::fflush(nullptr);
  // Not exit(): the test program's static objects (gtest's, its working folder) are not this
  // process's to destroy.
  ::_exit(status);
}

[[noreturn]] void serve(int fd) {
  ::prctl(PR_SET_PDEATHSIG, SIGKILL);
  for (;;) {
    auto request = receive_strings(fd);
    if (!request || request.value().size() < 4) ::_exit(0);
    const pid_t child = ::fork();
    if (child == 0) {
      ::close(fd);
      run_command(*request);
    }
    int32_t status = 127;
    int st = 0;
    if (child > 0) {
      while (::waitpid(child, &st, 0) < 0 && errno == EINTR) {
      }
      status = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
    }
    if (!write_all(fd, &status, sizeof status)) ::_exit(0);
  }
}

class Zygote {
 public:
  static Zygote& get() {
    static Zygote zygote;
    return zygote;
  }
  void start() {
    int fds[2];
    if (::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, fds) != 0) throw std::runtime_error("socketpair failed");
    std::cout.flush();
    std::cerr.flush();
    std::fflush(nullptr);  // or the children would print what the test had buffered
    const pid_t pid = ::fork();
    if (pid < 0) throw std::runtime_error("fork failed");
    if (pid == 0) {
      ::close(fds[0]);
      serve(fds[1]);
    }
    ::close(fds[1]);
    fd_ = fds[0];
    pid_ = pid;
  }
  bool running() const { return pid_ > 0; }
  CommandResult run(const std::vector<std::string>& argv) {
    std::lock_guard lock(mutex_);
    const fs::path log = fs::temp_directory_path() /
                         ("fvl-cli-" + std::to_string(::getpid()) + "-" + std::to_string(++commands_) + ".log");
    std::vector<std::string> request{fs::current_path().string(), log.string(), std::to_string(argv.size())};
    request.insert(request.end(), argv.begin(), argv.end());
    for (char** e = environ; *e; ++e) request.emplace_back(*e);
    int32_t status = 0;
    if (!send_strings(fd_, request) || !read_all(fd_, &status, sizeof status))
      throw std::runtime_error("the process that forks fvl's commands has stopped");
    CommandResult r;
    r.exit_code = status;
    std::ifstream in(log, std::ios::binary);
    std::ostringstream ss;
    ss << in.rdbuf();
    r.output = ss.str();
    std::error_code ec;
    fs::remove(log, ec);
    return r;
  }
  ~Zygote() {
    if (fd_ >= 0) ::close(fd_);  // it sees the end of its input and exits
    if (pid_ > 0) ::waitpid(pid_, nullptr, 0);
  }

 private:
  Zygote() = default;
  std::mutex mutex_;
  int fd_ = -1;
  pid_t pid_ = -1;
  int commands_ = 0;
};

/// The shell words of `args` when they are plain words (quotes and $VARIABLES expanded as sh
/// would); nothing when they need a shell (redirections, pipes, command substitution).
std::optional<std::vector<std::string>> plain_words(const std::string& args) {
  wordexp_t we{};
  const int rc = ::wordexp(args.c_str(), &we, WRDE_NOCMD | WRDE_UNDEF);
  if (rc != 0) {
    if (rc == WRDE_NOSPACE) ::wordfree(&we);
    return std::nullopt;
  }
  std::vector<std::string> words(we.we_wordv, we.we_wordv + we.we_wordc);
  ::wordfree(&we);
  return words;
}
}  // namespace

void run_cli_in_forks(CliMain cli) { g_cli = cli; }

void start_cli_zygote() {
  const char* mode = std::getenv("FVL_TEST_CLI");
  if (g_cli && !(mode && std::string(mode) == "exec") && !Zygote::get().running()) Zygote::get().start();
}

std::optional<CommandResult> run_cli_forked(const std::string& args) {
  if (!Zygote::get().running()) return std::nullopt;
  auto words = plain_words(args);
  if (!words) return std::nullopt;
  std::vector<std::string> argv{cli_path().string(), "--quiet"};
  argv.insert(argv.end(), words->begin(), words->end());
  return Zygote::get().run(argv);
}

}  // namespace fvl::test

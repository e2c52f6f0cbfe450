#include "support/test_support.hpp"

#include <gtest/gtest.h>

#include <fcntl.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstdlib>
#include <chrono>
#include <sstream>
#include <thread>
#include <cstdio>
#include <fstream>
#include <memory>
#include <random>

namespace fvl::test {
namespace fs = std::filesystem;

TempDir::TempDir(const std::string& tag) {
  std::random_device rd;
  path_ = fs::temp_directory_path() / (tag + "-" + std::to_string(::getpid()) + "-" + std::to_string(rd()));
  fs::create_directories(path_);
}

TempDir::~TempDir() {
  std::error_code ec;
  fs::remove_all(path_, ec);
}

fs::path data_dir() {
  const char* env = std::getenv("FVL_DATA_DIR");
  return fs::path(env && *env ? env : FVL_TEST_DATA_DIR);
}
fs::path source_dir() { return fs::path(FVL_SOURCE_DIR); }
bool sanitized() {
#ifdef FVL_SANITIZED
  return true;
#else
  return false;
#endif
}

fs::path build_dir() { return fs::path(FVL_BUILD_DIR); }
fs::path kitti_dir() { return data_dir() / "kitti-tracking"; }

std::string missing_data(const fs::path& what) {
  return "needs " + (data_dir() / what).string() +
         ": real KITTI data, not in the repository; get it as docs/DATA.md says and set FVL_DATA_DIR to its folder";
}

ScopedEnv::ScopedEnv(std::initializer_list<std::pair<const char*, const char*>> vars) {
  for (const auto& [k, v] : vars) {
    const char* old = std::getenv(k);
    saved_.push_back({k, old ? std::optional<std::string>(old) : std::nullopt});
    if (v) ::setenv(k, v, 1);
    else ::unsetenv(k);
  }
}

ScopedEnv::~ScopedEnv() {
  for (auto it = saved_.rbegin(); it != saved_.rend(); ++it) {
    if (it->second) ::setenv(it->first.c_str(), it->second->c_str(), 1);
    else ::unsetenv(it->first.c_str());
  }
}

void write_text(const fs::path& path, const std::string& text) {
  if (!path.parent_path().empty()) fs::create_directories(path.parent_path());
  std::ofstream(path, std::ios::binary) << text;
}

fs::path cli_path() { return fs::path(FVL_CLI_PATH); }

std::string quoted(const std::filesystem::path& p) {
  // Appended piece by piece: gcc 12 warns (-Wstringop-overflow, a false positive) on "'" + s + "'".
  std::string s = "'";
  s += p.string();
  s += '\'';
  return s;
}

CommandResult run_cli(const std::string& args) {
  if (auto forked = run_cli_forked(args)) return *forked;
  return run_shell(std::string("'") + FVL_CLI_PATH + "' --quiet " + args);
}

CommandResult run_shell(const std::string& command) {
  const std::string cmd = "{ " + command + "; } 2>&1";
  CommandResult r;
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return {127, "popen failed"};
  std::array<char, 4096> buf;
  std::size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) r.output.append(buf.data(), n);
  const int status = ::pclose(p);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128;
  return r;
}

extern "C" char** environ;

CliProcess::CliProcess(const std::vector<std::string>& args, const fs::path& log, const Options& options)
    : log_(log) {
  // Everything the child needs is built before fork: after it only async-signal-safe calls.
  std::vector<std::string> argv_s{options.program.empty() ? cli_path().string() : options.program.string()};
  argv_s.insert(argv_s.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : argv_s) argv.push_back(a.data());
  argv.push_back(nullptr);
  std::vector<std::string> env_s;
  for (char** e = environ; *e; ++e) env_s.emplace_back(*e);
  env_s.insert(env_s.end(), options.env.begin(), options.env.end());
  std::vector<char*> envp;
  for (auto& e : env_s) envp.push_back(e.data());
  envp.push_back(nullptr);
  // The output goes through a pipe, not straight to the log file: a file-size limit on the
  // child must not cut its own error message.
  int fds[2];
  if (::pipe(fds) != 0) throw std::runtime_error("pipe failed");
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error("fork failed");
  if (pid == 0) {
    ::dup2(fds[1], 1);
    ::dup2(fds[1], 2);
    ::close(fds[0]);
    ::close(fds[1]);
    if (options.file_size_limit >= 0) {
      struct sigaction sa {};
      sa.sa_handler = SIG_IGN;
      ::sigaction(SIGXFSZ, &sa, nullptr);
      const rlimit limit{static_cast<rlim_t>(options.file_size_limit), static_cast<rlim_t>(options.file_size_limit)};
      ::setrlimit(RLIMIT_FSIZE, &limit);
    }
    ::execve(argv[0], argv.data(), envp.data());
    ::_exit(127);
  }
  ::close(fds[1]);
  pid_ = pid;
  reader_ = std::thread([fd = fds[0], path = log_] {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    char buf[4096];
    for (ssize_t n; (n = ::read(fd, buf, sizeof buf)) != 0;) {
      if (n < 0) {
        if (errno == EINTR) continue;
        break;
      }
      out.write(buf, n);
      out.flush();
    }
    ::close(fd);
  });
}

CliProcess::~CliProcess() {
  if (running()) {
    ::kill(pid_, SIGKILL);
    wait(60);
  }
  if (reader_.joinable()) reader_.join();
}

void CliProcess::signal(int sig) const { ::kill(pid_, sig); }

bool CliProcess::running() {
  if (status_ >= 0) return false;
  int st = 0;
  const pid_t r = ::waitpid(pid_, &st, WNOHANG);
  if (r == 0) return true;
  status_ = r == pid_ ? (WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st)) : 255;
  return false;
}

int CliProcess::wait(double timeout_seconds) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_seconds);
  while (running()) {
    if (std::chrono::steady_clock::now() > end) return -1;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  // The pipe closes when the process and any children it left have gone.
  if (reader_.joinable()) reader_.join();
  return status_;
}

std::string CliProcess::output() const {
  std::ifstream in(log_, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

namespace {
// Every test program runs in a fresh temporary folder of its own, which must still be empty when
// it ends: a test writes only into its TempDirs, and the fvl commands it runs only where they are
// asked to (--out, --json), never into the folder they were started in.
class OwnWorkingFolder : public ::testing::Environment {
 public:
  void SetUp() override {
    dir_ = std::make_unique<TempDir>("fvl-cwd");
    fs::current_path(dir_->path());
    start_cli_zygote();
  }
  void TearDown() override {
    std::string stray;
    for (const auto& e : fs::directory_iterator(dir_->path())) stray.append(" ").append(e.path().filename().string());
    EXPECT_TRUE(stray.empty()) << "written into the test's working folder, unasked:" << stray;
    fs::current_path(fs::temp_directory_path());
    dir_.reset();
  }

 private:
  std::unique_ptr<TempDir> dir_;
};
[[maybe_unused]] const auto* const kOwnWorkingFolder = ::testing::AddGlobalTestEnvironment(new OwnWorkingFolder);
}  // namespace

bool wait_until(CliProcess& p, const std::function<bool()>& condition, double timeout_seconds) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_seconds);
  while (std::chrono::steady_clock::now() < end) {
    if (condition()) return true;
    if (!p.running()) return condition();
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return false;
}

}  // namespace fvl::test

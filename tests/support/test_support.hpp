#pragma once
// Shared helpers of the unit tests: scratch folders, the data folder, running the CLI.

#include <exception>
#include <filesystem>
#include <functional>
#include <initializer_list>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "fvl/core/error.hpp"

namespace fvl::test {

/// The message of the InputError `f` throws: "" when it throws nothing, "not an InputError: ..."
/// when it throws something else.
template <class F>
std::string input_error(F&& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  } catch (const std::exception& e) {
    return std::string("not an InputError: ") + e.what();
  }
  return "";
}

/// A fresh empty folder under the system temp dir, removed when the object dies.
class TempDir {
 public:
  explicit TempDir(const std::string& tag = "fvl");
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

/// The data folder of docs/DATA.md (real KITTI samples): FVL_DATA_DIR, else the build's
/// FVL_TEST_DATA_DIR (a CMake setting; by default shared/data beside the source tree). Tests
/// that need it skip when it is absent, with missing_data()'s message.
std::filesystem::path data_dir();
/// The source tree (scripts/, tests/data/).
std::filesystem::path source_dir();
/// The build folder the tests were built in (what `cmake --install` installs from).
std::filesystem::path build_dir();
/// Whether the build has the sanitizers (FVL_SANITIZE, make asan).
bool sanitized();
/// data_dir()/kitti-tracking (labels, calib, detections).
std::filesystem::path kitti_dir();
/// The skip message of a test that needs `what` (a path under data_dir()): where it looked, and
/// how to give it (docs/DATA.md, FVL_DATA_DIR).
std::string missing_data(const std::filesystem::path& what);

/// Sets environment variables for the life of the object (a null value unsets one), restoring what
/// was there.
class ScopedEnv {
 public:
  ScopedEnv(std::initializer_list<std::pair<const char*, const char*>> vars);
  ~ScopedEnv();
  ScopedEnv(const ScopedEnv&) = delete;
  ScopedEnv& operator=(const ScopedEnv&) = delete;

 private:
  std::vector<std::pair<std::string, std::optional<std::string>>> saved_;
};

/// Writes text to a file (creating folders).
void write_text(const std::filesystem::path& path, const std::string& text);

struct CommandResult {
  int exit_code = 0;
  std::string output;  ///< stdout and stderr together
};
/// `p` in single quotes, for the shell lines of run_cli.
std::string quoted(const std::filesystem::path& p);
/// Runs `fvl --quiet args` (`args` a shell-quoted string) and captures its output. In a test linked
/// with fvl's commands (tests/CMakeLists.txt), plain words run in a fork of the test program
/// (forked_cli.cpp), else the built binary starts through the shell.
CommandResult run_cli(const std::string& args);
/// The built `fvl` binary (for commands run_cli cannot express: environment, several at once).
std::filesystem::path cli_path();
/// Runs a shell command, capturing stdout and stderr together.
CommandResult run_shell(const std::string& command);

/// fvl's whole command line (fvl::cli::run), for run_cli_in_forks.
using CliMain = int (*)(int argc, char** argv);
/// Makes run_cli run commands through `cli` in forks of this program (support/cli_in_process.cpp
/// calls it when the test links fvl's commands).
void run_cli_in_forks(CliMain cli);
/// Forks the process that forks the commands, once, before the first test (the working-folder
/// environment calls it); nothing without run_cli_in_forks or with FVL_TEST_CLI=exec.
void start_cli_zygote();
/// The command in a fork when it can run so (plain words, the zygote started), else nothing.
std::optional<CommandResult> run_cli_forked(const std::string& args);

/// The built `fvl` started as a child process (argv, not a shell line), its stdout and stderr
/// going to a log file, for the tests that kill, signal or starve it.
class CliProcess {
 public:
  struct Options {
    std::vector<std::string> env;  ///< "NAME=value" added to the environment
    long file_size_limit = -1;     ///< RLIMIT_FSIZE in bytes, with SIGXFSZ ignored (writes fail with EFBIG)
    std::filesystem::path program; ///< another program than fvl (a server a test talks to)
  };
  CliProcess(const std::vector<std::string>& args, const std::filesystem::path& log, const Options& options);
  CliProcess(const std::vector<std::string>& args, const std::filesystem::path& log)
      : CliProcess(args, log, Options{}) {}
  ~CliProcess();  ///< kills the process if it still runs
  CliProcess(const CliProcess&) = delete;
  CliProcess& operator=(const CliProcess&) = delete;

  int pid() const { return pid_; }
  void signal(int sig) const;
  /// Waits for the exit: the exit status, or 128 + the signal that ended it; -1 on timeout.
  int wait(double timeout_seconds = 600);
  /// True while it runs (reaps it when it has ended).
  bool running();
  std::string output() const;  ///< the log so far

 private:
  int pid_ = -1;
  int status_ = -1;
  std::filesystem::path log_;
  std::thread reader_;  ///< copies the child's output into the log
};

/// Waits until `condition` holds or the process ends or `timeout_seconds` pass; returns whether
/// the condition held.
bool wait_until(CliProcess& p, const std::function<bool()>& condition, double timeout_seconds = 300);

}  // namespace fvl::test

#pragma once
// A clean stop on Ctrl-C (SIGINT) or `kill` (SIGTERM): long commands (simulate, extract, train,
// predict, demo; eval between its chunks) poll stop_requested() between their atomic writes,
// finish the one in progress, and throw Stopped, which says what is already on disk and how to
// continue. A second signal kills at once (the handler is one-shot), for a job stuck where it
// does not poll.

#include <stdexcept>
#include <string>

namespace fvl {

/// Installs the SIGINT and SIGTERM handlers (the `fvl` command does, once, at start).
void install_stop_handlers();

/// True once SIGINT or SIGTERM arrived (or request_stop() was called).
bool stop_requested();
/// The signal that asked for the stop (SIGINT, SIGTERM; 0 before any).
int stop_signal();
/// Asks for a stop as a signal would (tests, and an embedding program's own stop button).
void request_stop(int signal);
/// Forgets a stop request (tests running several commands in one process).
void clear_stop_request();

/// A long command stopped on request. `what()` says where it stopped and how to resume.
class Stopped : public std::runtime_error {
 public:
  Stopped(int signal, const std::string& message) : std::runtime_error(message), signal_(signal) {}
  int signal() const { return signal_; }

 private:
  int signal_;
};

/// Throws Stopped(stop_signal(), message) when a stop was requested.
void throw_if_stop_requested(const std::string& message);

/// "SIGINT", "SIGTERM" or "signal N".
std::string signal_name(int signal);

/// Test hook for the kill/resume tests: with FVL_KILL_AT="<point>:<n>" in the environment, the
/// n-th call with that point kills the process with SIGKILL, as a crash or `kill -9` would, at
/// a moment a timer could not hit reliably. Points: "commit <file name>" (a file's temporary is
/// complete, the rename not done: core/io.hpp), "train step", "simulate frame", "extract frame".
/// Without the variable it costs a load and a compare.
void kill_point(const std::string& point);

}  // namespace fvl

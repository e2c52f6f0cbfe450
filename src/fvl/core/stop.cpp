#include "fvl/core/stop.hpp"

#include <unistd.h>

#include <atomic>
#include <csignal>
#include <cstdlib>
#include <cstring>

namespace fvl {
namespace {

std::atomic<int> g_signal{0};

extern "C" void on_stop_signal(int sig) {
  g_signal.store(sig);
  // write() is async-signal-safe; the message tells the user the job is not hung.
  const char msg[] = "\nfvl: stopping after the current write (send the signal again to kill at once)\n";
  [[maybe_unused]] const ssize_t n = ::write(STDERR_FILENO, msg, sizeof msg - 1);
}

}  // namespace

void install_stop_handlers() {
  struct sigaction sa {};
  sa.sa_handler = on_stop_signal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESETHAND;  // the second signal takes the default action: the process dies
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
}

bool stop_requested() { return g_signal.load(std::memory_order_relaxed) != 0; }
int stop_signal() { return g_signal.load(); }
void request_stop(int signal) { g_signal.store(signal); }
void clear_stop_request() { g_signal.store(0); }

void throw_if_stop_requested(const std::string& message) {
  if (const int s = g_signal.load(); s != 0) throw Stopped(s, message);
}

void kill_point(const std::string& point) {
  static const std::string spec = [] {
    const char* v = std::getenv("FVL_KILL_AT");
    return std::string(v ? v : "");
  }();
  if (spec.empty()) return;
  const auto colon = spec.rfind(':');
  if (spec.compare(0, colon, point) != 0 || colon != point.size()) return;
  static std::atomic<int> seen{0};
  if (++seen == std::atoi(spec.c_str() + colon + 1)) ::kill(::getpid(), SIGKILL);
}

std::string signal_name(int signal) {
  switch (signal) {
    case SIGINT: return "SIGINT";
    case SIGTERM: return "SIGTERM";
    default: return "signal " + std::to_string(signal);
  }
}

}  // namespace fvl

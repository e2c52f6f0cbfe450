#include "terminal_progress.hpp"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>

#include <fmt/format.h>

namespace fvl::cli {
namespace {

class TerminalBar : public ProgressTask {
 public:
  TerminalBar(std::string label, std::string unit)
      : label_(std::move(label)), unit_(std::move(unit)), start_(std::chrono::steady_clock::now()),
        last_draw_(start_), tty_(::isatty(STDERR_FILENO)) {}

  void update(std::int64_t done, std::int64_t total, const std::string& status) override {
    const auto now = std::chrono::steady_clock::now();
    if (tty_) {
      if (now - last_draw_ > std::chrono::milliseconds(100)) draw(done, total, status, false);
    } else if (total > 0) {
      const int decile = static_cast<int>(10 * done / total);
      if (decile != last_decile_ && decile < 10) {
        last_decile_ = decile;
        draw(done, total, status, false);
      }
    }
  }

  void finish(std::int64_t done, std::int64_t total, const std::string& status) override {
    draw(done, total, status, true);
  }

 private:
  void draw(std::int64_t done, std::int64_t total, const std::string& status, bool final) {
    last_draw_ = std::chrono::steady_clock::now();
    const double elapsed = std::chrono::duration<double>(last_draw_ - start_).count();
    const double rate = elapsed > 0 ? done / elapsed : 0;
    std::string bar;
    if (total > 0) {
      const int width = 24;
      const double frac = std::min(1.0, static_cast<double>(done) / total);
      const int full = static_cast<int>(frac * width);
      bar = fmt::format("[{}{}] {:3.0f}% {}/{} ", std::string(full, '#'), std::string(width - full, '.'), 100 * frac,
                        done, total);
    } else {
      bar = fmt::format("{} ", done);
    }
    std::string timing = fmt::format("{:.1f} {}/s", rate, unit_);
    if (final) {
      timing += ", took " + format_duration(elapsed);
    } else if (total > 0 && rate > 0) {
      timing += ", ETA " + format_duration((total - done) / rate);
    }
    const std::string line = fmt::format("{} {}{}{}{}", label_, bar, timing, status.empty() ? "" : "  ", status);
    if (tty_) {
      std::fprintf(stderr, "\r\033[K%s%s", line.c_str(), final ? "\n" : "");
    } else {
      std::fprintf(stderr, "%s\n", line.c_str());
    }
    std::fflush(stderr);
  }

  std::string label_, unit_;
  std::chrono::steady_clock::time_point start_, last_draw_;
  int last_decile_ = -1;
  bool tty_;
};

class TerminalProgress : public ProgressSink {
 public:
  std::unique_ptr<ProgressTask> begin(const std::string& label, std::int64_t, const std::string& unit) override {
    return std::make_unique<TerminalBar>(label, unit);
  }
};

}  // namespace

std::shared_ptr<ProgressSink> terminal_progress() { return std::make_shared<TerminalProgress>(); }

}  // namespace fvl::cli

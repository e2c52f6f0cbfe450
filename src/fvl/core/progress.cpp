#include "fvl/core/progress.hpp"

#include <cmath>
#include <mutex>

#include <fmt/format.h>

namespace fvl {
namespace {
std::mutex g_sink_mutex;
std::shared_ptr<ProgressSink> g_sink;
}  // namespace

void set_progress_sink(std::shared_ptr<ProgressSink> sink) {
  const std::lock_guard lock(g_sink_mutex);
  g_sink = std::move(sink);
}

std::shared_ptr<ProgressSink> progress_sink() {
  const std::lock_guard lock(g_sink_mutex);
  return g_sink;
}

ScopedProgressSink::ScopedProgressSink(std::shared_ptr<ProgressSink> sink) : previous_(progress_sink()) {
  set_progress_sink(std::move(sink));
}

ScopedProgressSink::~ScopedProgressSink() { set_progress_sink(std::move(previous_)); }

std::string format_duration(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  if (s < 60) return fmt::format("{:.1f}s", s);
  const long t = std::lround(s);
  if (t < 3600) return fmt::format("{}m{:02d}s", t / 60, static_cast<int>(t % 60));
  return fmt::format("{}h{:02d}m", t / 3600, static_cast<int>((t % 3600) / 60));
}

Progress::Progress(std::string label, std::int64_t total, std::string unit)
    : total_(total), start_(std::chrono::steady_clock::now()) {
  if (const auto sink = progress_sink()) task_ = sink->begin(label, total, unit);
}

Progress::~Progress() {
  // A sink's failure must not escape a destructor that may run during unwinding.
  try {
    finish();
  } catch (...) {
  }
}

double Progress::elapsed_seconds() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
}

void Progress::advance(std::int64_t n, const std::string& status) {
  done_ += n;
  if (!status.empty()) status_ = status;
  if (task_ && !finished_) task_->update(done_, total_, status_);
}

void Progress::finish(const std::string& status) {
  if (finished_) return;
  finished_ = true;
  if (!status.empty()) status_ = status;
  if (task_) task_->finish(done_, total_, status_);
}

}  // namespace fvl

#pragma once
// A progress bar for long work: done/total, rate, ETA and a free status text, on stderr.
// On a terminal it redraws one line; in a log (CI, `| tee`) it prints a line every 10%.

#include <chrono>
#include <cstdint>
#include <string>

namespace fvl {

class ProgressBar {
 public:
  /// `unit` names what is counted ("videos", "samples"); `total` may be 0 when unknown.
  ProgressBar(std::string label, std::int64_t total, std::string unit = "it");
  ~ProgressBar();
  ProgressBar(const ProgressBar&) = delete;
  ProgressBar& operator=(const ProgressBar&) = delete;

  /// Advances by `n`; `status` (e.g. "loss 0.0213") is shown after the figures.
  void advance(std::int64_t n = 1, const std::string& status = "");
  void set_status(const std::string& status);
  /// The total, once known (0: unknown).
  void set_total(std::int64_t total) { total_ = total; }
  /// Prints the final line (once); called by the destructor if not before.
  void finish(const std::string& status = "");

  std::int64_t done() const { return done_; }
  double elapsed_seconds() const;

  /// Silences every bar of the process (tests, --quiet).
  static void set_enabled(bool enabled);

 private:
  void draw(bool final);

  std::string label_, unit_, status_;
  std::int64_t total_, done_ = 0;
  std::chrono::steady_clock::time_point start_, last_draw_;
  int last_decile_ = -1;
  bool finished_ = false, tty_;
};

/// "1h02m", "3m05s", "12.3s": durations as a person reads them.
std::string format_duration(double seconds);

}  // namespace fvl

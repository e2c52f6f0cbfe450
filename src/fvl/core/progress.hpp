#pragma once
// Progress of long work, reported through a callback: the library says what it is doing (a
// label, a total, what is counted, how far it is, a status text, when it is done) and a sink the
// program installs decides what to show. With no sink installed, nothing is shown: a program
// using the library gets no terminal output unless it asks. The fvl command line installs its
// terminal bar (apps/fvl/terminal_progress.hpp); a GUI, a logger or a test installs its own.
//
// Why one sink for the process rather than a sink in every options struct: progress comes from
// deep inside (the detector under the extraction under a job pool, the epochs of a training under
// a launcher), so a sink passed down would travel through a dozen signatures that have nothing
// else to do with it, and a forgotten one would go silent without anyone noticing. Who shows
// progress is a decision of the program, taken once, like where its log goes.

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>

namespace fvl {

/// What a sink hears of one piece of long work, from its start to its end. Each call carries
/// the whole state, so a sink keeps nothing but what it draws. Calls of one task come from one
/// thread at a time; tasks of a process may run on different threads at once.
class ProgressTask {
 public:
  virtual ~ProgressTask() = default;
  /// `done` of `total` units so far (`total` 0: unknown), `status` the latest status text.
  virtual void update(std::int64_t done, std::int64_t total, const std::string& status) = 0;
  /// The work is over (finished or abandoned by an exception); called once, last.
  virtual void finish(std::int64_t done, std::int64_t total, const std::string& status) = 0;
};

/// The receiver of every task's events; begin() may be called from several threads at once.
class ProgressSink {
 public:
  virtual ~ProgressSink() = default;
  /// A task starts: `label` says what ("epoch 3/30", "simulate"), `unit` what is counted.
  virtual std::unique_ptr<ProgressTask> begin(const std::string& label, std::int64_t total,
                                              const std::string& unit) = 0;
};

/// Installs the sink that hears the tasks started from now on (nullptr: none, the default).
void set_progress_sink(std::shared_ptr<ProgressSink> sink);
/// The installed sink (nullptr when none).
std::shared_ptr<ProgressSink> progress_sink();

/// Installs a sink for a scope and puts back the one before (tests, a quiet part of a program).
class ScopedProgressSink {
 public:
  explicit ScopedProgressSink(std::shared_ptr<ProgressSink> sink);
  ~ScopedProgressSink();
  ScopedProgressSink(const ScopedProgressSink&) = delete;
  ScopedProgressSink& operator=(const ScopedProgressSink&) = delete;

 private:
  std::shared_ptr<ProgressSink> previous_;
};

/// One piece of long work as the code doing it sees it: counts, keeps the time, and tells the
/// sink installed when it began (if any). Finished by finish() or, at the latest, its destructor.
class Progress {
 public:
  /// `unit` names what is counted ("videos", "samples"); `total` may be 0 when unknown.
  Progress(std::string label, std::int64_t total, std::string unit = "it");
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  /// Advances by `n`; `status` (e.g. "loss 0.0213"), if not empty, replaces the status text.
  void advance(std::int64_t n = 1, const std::string& status = "");
  /// Replaces the status text; the sink hears it with the next advance or finish.
  void set_status(const std::string& status) { status_ = status; }
  /// The total, once known (0: unknown).
  void set_total(std::int64_t total) { total_ = total; }
  /// Ends the task (once; later calls do nothing).
  void finish(const std::string& status = "");

  std::int64_t done() const { return done_; }
  double elapsed_seconds() const;

 private:
  std::unique_ptr<ProgressTask> task_;
  std::string status_;
  std::int64_t total_, done_ = 0;
  std::chrono::steady_clock::time_point start_;
  bool finished_ = false;
};

/// "1h02m", "3m05s", "12.3s": durations as a person reads them.
std::string format_duration(double seconds);

}  // namespace fvl

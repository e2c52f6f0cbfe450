#pragma once
// A progress sink that records every event (core/progress.hpp), for the tests that check what a
// run reports.

#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "fvl/core/progress.hpp"

namespace fvl::test {

/// One task as the sink heard it.
struct RecordedTask {
  std::string label, unit;
  std::int64_t begin_total = 0;  ///< the total begin() was given
  std::int64_t updates = 0;      ///< update() calls
  std::int64_t done = 0, total = 0;  ///< the latest figures (update or finish)
  std::string status;                ///< the latest status text
  int finishes = 0;                  ///< finish() calls (1 when the task ended properly)
  bool updated_after_finish = false;
};

class ProgressRecorder : public ProgressSink {
 public:
  std::unique_ptr<ProgressTask> begin(const std::string& label, std::int64_t total, const std::string& unit) override {
    const std::lock_guard lock(mutex_);
    auto task = std::make_shared<RecordedTask>();
    task->label = label;
    task->unit = unit;
    task->begin_total = total;
    tasks_.push_back(task);
    return std::make_unique<Task>(tasks_.back(), mutex_);
  }
  /// The tasks in the order they began (a copy: tasks may still run).
  std::vector<RecordedTask> tasks() const {
    const std::lock_guard lock(mutex_);
    std::vector<RecordedTask> out;
    for (const auto& t : tasks_) out.push_back(*t);
    return out;
  }

 private:
  class Task : public ProgressTask {
   public:
    Task(std::shared_ptr<RecordedTask> t, std::mutex& m) : t_(std::move(t)), m_(m) {}
    void update(std::int64_t done, std::int64_t total, const std::string& status) override {
      const std::lock_guard lock(m_);
      if (t_->finishes > 0) t_->updated_after_finish = true;
      ++t_->updates;
      set(done, total, status);
    }
    void finish(std::int64_t done, std::int64_t total, const std::string& status) override {
      const std::lock_guard lock(m_);
      ++t_->finishes;
      set(done, total, status);
    }

   private:
    void set(std::int64_t done, std::int64_t total, const std::string& status) {
      t_->done = done;
      t_->total = total;
      t_->status = status;
    }
    std::shared_ptr<RecordedTask> t_;
    std::mutex& m_;
  };

  mutable std::mutex mutex_;
  std::vector<std::shared_ptr<RecordedTask>> tasks_;
};

}  // namespace fvl::test

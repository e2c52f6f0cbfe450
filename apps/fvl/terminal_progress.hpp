#pragma once
// fvl's progress bars: every task the library or a command reports (core/progress.hpp) drawn on
// stderr as done/total, rate, ETA and the status text. On a terminal a bar redraws one line;
// in a log (CI, `| tee`) it prints a line every 10%.

#include <memory>

#include "fvl/core/progress.hpp"

namespace fvl::cli {

/// The sink main() installs unless --quiet.
std::shared_ptr<ProgressSink> terminal_progress();

}  // namespace fvl::cli

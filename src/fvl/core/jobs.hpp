#pragma once
// The one pool for jobs of whole videos (fvl simulate, fvl extract): a video is minutes of work,
// so a shared counter of the next index is all the scheduling needed.

#include <functional>

namespace fvl {

/// Runs task(i) for every i in [0, count), on min(jobs, count) threads, the calling thread being
/// one of them (`jobs` <= 0: one per core). Indices start in increasing order. Once a task throws,
/// no new index starts; the running tasks finish, then the first exception is rethrown. A task
/// that should end early on a stop request (core/stop.hpp) checks for it itself, and throws
/// Stopped or returns.
void run_jobs(int count, int jobs, const std::function<void(int)>& task);

/// The threads run_jobs(count, jobs, ...) uses: min(jobs, count), jobs <= 0 meaning one per core;
/// at least 1.
int job_threads(int count, int jobs);

}  // namespace fvl

#pragma once
// One place that sets the compute threads: torch's intra-op threads to the cores and OpenBLAS to
// one thread, since torch's threads and OpenBLAS's own pool fight over the cores otherwise
// (training measured 2.2x slower on a 2-core machine).

namespace fvl {

/// `threads` = 0 means all cores. Safe to call more than once.
void configure_threads(int threads = 0);

/// The thread count configure_threads() settled on.
int compute_threads();

/// Sets OpenBLAS's thread count where OpenBLAS is the BLAS in use; returns false otherwise.
bool set_blas_threads(int threads);

}  // namespace fvl

#pragma once
// What the speed figures of fvl bench and fvl bench online are quoted with: the machine's
// load, and its arithmetic peaks measured in the same run (kernels/gemm.hpp).

#include <nlohmann/json.hpp>

namespace fvl::cli {

/// The 1-minute load average, or -1: a shared machine makes every figure pessimistic.
double load_average();
/// "load average L on N cores before the run" (and a warning when the machine is busy).
void print_load(double load);

/// GFLOP/s of vfmadd231ps and vdpbf16ps loops on one thread and on `threads` at once (0: the
/// instruction is not available).
struct Peaks {
  int threads = 1;
  double fp32_one = 0, fp32_all = 0, bf16_one = 0, bf16_all = 0;
  nlohmann::json to_json() const;
  /// The four figures on one line.
  void print(int threads) const;
};
Peaks measure_peaks(int threads);

}  // namespace fvl::cli

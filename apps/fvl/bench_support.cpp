#include "bench_support.hpp"

#include <cstdio>
#include <fstream>
#include <thread>

#include "fvl/kernels/gemm.hpp"

namespace fvl::cli {

double load_average() {
  std::ifstream in("/proc/loadavg");
  double l = -1;
  in >> l;
  return in ? l : -1;
}

void print_load(double load) {
  if (load < 0) return;
  const unsigned cores = std::thread::hardware_concurrency();
  std::printf("load average %.1f on %u cores before the run%s\n", load, cores,
              load > 0.5 * cores ? " (busy: figures are pessimistic, ratios less so)" : "");
}

nlohmann::json Peaks::to_json() const {
  return {{"threads", threads}, {"fp32_fma_1_thread", fp32_one}, {"fp32_fma_all", fp32_all},
          {"bf16_dot_1_thread", bf16_one}, {"bf16_dot_all", bf16_all}};
}

void Peaks::print(int n) const {
  std::printf("measured peaks (GFLOP/s, this run): fp32 FMA %.0f on 1 thread, %.0f on %d; bf16 vdpbf16ps ", fp32_one,
              fp32_all, n);
  if (bf16_one > 0)
    std::printf("%.0f on 1 thread, %.0f on %d\n", bf16_one, bf16_all, n);
  else
    std::printf("not available\n");
}

Peaks measure_peaks(int threads) {
  Peaks p;
  p.threads = threads;
  p.fp32_one = kernels::measure_peak_gflops(kernels::Precision::Fp32, 1);
  p.fp32_all = threads > 1 ? kernels::measure_peak_gflops(kernels::Precision::Fp32, threads) : p.fp32_one;
  p.bf16_one = kernels::measure_peak_gflops(kernels::Precision::Bf16, 1);
  p.bf16_all = threads > 1 ? kernels::measure_peak_gflops(kernels::Precision::Bf16, threads) : p.bf16_one;
  return p;
}

}  // namespace fvl::cli

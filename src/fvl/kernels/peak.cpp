// The CPU's arithmetic peak, measured: independent chains of vfmadd231ps (fp32) or vdpbf16ps
// (bf16) on every thread at once, enough chains to hide the instructions' latency. The figure
// the kernels are quoted against (`fvl bench`).
#include <immintrin.h>
#include <omp.h>

#include <chrono>

#include "fvl/kernels/gemm.hpp"

namespace fvl::kernels {
namespace {

constexpr int kChains = 16;          // accumulators: latency x throughput of both instructions
constexpr int64_t kSteps = 1 << 25;  // per round and thread: 2^25 x 16 instructions, about 0.1 s

// The accumulators' sum, so the compiler cannot drop the loop.
[[gnu::target("avx512f")]] inline float lanes_sum(const __m512 (&acc)[kChains]) {
  float lanes[16], sum = 0;
  for (int i = 0; i < kChains; ++i) {
    _mm512_storeu_ps(lanes, acc[i]);
    for (float v : lanes) sum += v;
  }
  return sum;
}

[[gnu::target("avx512f")]] float fma_loop(int64_t steps) {
  __m512 acc[kChains];
  const __m512 a = _mm512_set1_ps(1.0000001f), b = _mm512_set1_ps(0.9999999f);
  for (int i = 0; i < kChains; ++i) acc[i] = _mm512_set1_ps(float(i));
  for (int64_t s = 0; s < steps; ++s)
#pragma GCC unroll 16
    for (int i = 0; i < kChains; ++i) acc[i] = _mm512_fmadd_ps(acc[i], a, b);
  return lanes_sum(acc);
}

[[gnu::target("avx512f,avx512bw,avx512vl,avx512bf16")]] float dpbf16_loop(int64_t steps) {
  __m512 acc[kChains];
  const __m512bh a = _mm512_cvtne2ps_pbh(_mm512_set1_ps(1e-3f), _mm512_set1_ps(1e-3f));
  const __m512bh b = _mm512_cvtne2ps_pbh(_mm512_set1_ps(-1e-3f), _mm512_set1_ps(1e-3f));
  for (int i = 0; i < kChains; ++i) acc[i] = _mm512_set1_ps(float(i));
  for (int64_t s = 0; s < steps; ++s)
#pragma GCC unroll 16
    for (int i = 0; i < kChains; ++i) acc[i] = _mm512_dpbf16_ps(acc[i], a, b);
  return lanes_sum(acc);
}

}  // namespace

double measure_peak_gflops(Precision precision, int threads) {
  const bool bf16 = precision == Precision::Bf16;
  if (bf16 ? !bf16_supported() : !avx512_supported()) return 0;
  threads = std::max(1, threads);
  // flop per instruction: 16 lanes x 2 (fp32 FMA); 16 lanes x 2 bf16 pairs x 2 (vdpbf16ps).
  const double flop = double(kSteps) * kChains * (bf16 ? 64 : 32) * threads;
  double best = 0;
  float sink = 0;
  for (int round = 0; round < 3; ++round) {  // the best of three: the machine may be shared
    const auto start = std::chrono::steady_clock::now();
#pragma omp parallel num_threads(threads)
    {
      const float s = bf16 ? dpbf16_loop(kSteps) : fma_loop(kSteps);
#pragma omp atomic
      sink += s;
    }
    const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    best = std::max(best, flop / sec / 1e9);
  }
  volatile float kept = sink;  // the loops' results are used
  (void)kept;
  return best;
}

}  // namespace fvl::kernels

#pragma once
// The arithmetic of one Adam step over float arrays (train/adam.hpp wraps it in torch's optimizer):
//
//   m = b1 m + (1 - b1) g,   v = b2 v + (1 - b2) g^2,
//   p -= step_size * m / (sqrt(v) * inv_sqrt_bc2 + eps)
//
// step_size = lr / (1 - b1^t) and inv_sqrt_bc2 = 1 / sqrt(1 - b2^t), as libtorch computes it for
// float parameters. The step reads and writes 7 arrays of the parameters' size: at the paper's
// shapes (5.3 M parameters) it is memory-bound once vectorised. Why a kernel: GCC leaves the
// plain loop scalar (sqrtf may set errno, so every element branches), and that loop took a sixth
// of a bf16 training step. The AVX-512 path (chosen at run time, kernels::avx512()) uses the same
// operations in the same order without fused multiply-adds, so its results are bit-identical to
// the scalar path's: a training run does not depend on which one ran.

#include <cstdint>
#include <vector>

namespace fvl::kernels {

/// One parameter's arrays and its step's coefficients.
struct AdamArrays {
  float* p = nullptr;
  const float* g = nullptr;
  float* m = nullptr;
  float* v = nullptr;
  int64_t n = 0;
  float beta1 = 0.9f, beta2 = 0.999f, inv_sqrt_bc2 = 1, eps = 1e-8f, step_size = 0;
};

/// Updates every array in place, on up to `threads` threads in one parallel region: the elements
/// of all arrays together are split evenly, so small parameters cost no region of their own.
void adam_update(const std::vector<AdamArrays>& arrays, int threads);

}  // namespace fvl::kernels

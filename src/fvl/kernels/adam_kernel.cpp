#include "fvl/kernels/adam_kernel.hpp"

#include <immintrin.h>
#include <omp.h>

#include <algorithm>
#include <cmath>

#include "fvl/kernels/gemm.hpp"
#include "fvl/kernels/tile.hpp"

namespace fvl::kernels {

namespace {

// Below this many elements per thread the step runs on one thread (a region costs more).
constexpr int64_t kGrain = 1 << 15;

void update_scalar(const AdamArrays& a, int64_t i0, int64_t i1) {
  float* __restrict p = a.p;
  const float* __restrict g = a.g;
  float* __restrict m = a.m;
  float* __restrict v = a.v;
  for (int64_t i = i0; i < i1; ++i) {
    const float gi = g[i];
    const float mi = m[i] * a.beta1 + (1.0f - a.beta1) * gi;
    const float vi = v[i] * a.beta2 + (1.0f - a.beta2) * gi * gi;
    m[i] = mi;
    v[i] = vi;
    p[i] -= a.step_size * mi / (std::sqrt(vi) * a.inv_sqrt_bc2 + a.eps);
  }
}

// 16 elements from i (Tail: only the lanes of k, with masked loads and stores).
template <bool Tail>
[[gnu::target("avx512f"), gnu::optimize("fp-contract=off"), gnu::always_inline]] inline void update16(
    const AdamArrays& a, int64_t i, __mmask16 k, __m512 b1, __m512 c1, __m512 b2, __m512 c2, __m512 inv, __m512 eps,
    __m512 step) {
  const auto load = [k](const float* p) { return Tail ? _mm512_maskz_loadu_ps(k, p) : _mm512_loadu_ps(p); };
  const auto store = [k](float* p, __m512 x) { Tail ? _mm512_mask_storeu_ps(p, k, x) : _mm512_storeu_ps(p, x); };
  const __m512 g = load(a.g + i);
  const __m512 m = _mm512_add_ps(_mm512_mul_ps(load(a.m + i), b1), _mm512_mul_ps(c1, g));
  const __m512 v = _mm512_add_ps(_mm512_mul_ps(load(a.v + i), b2), _mm512_mul_ps(_mm512_mul_ps(c2, g), g));
  store(a.m + i, m);
  store(a.v + i, v);
  // The masked form: GCC 12's unmasked sqrt starts from _mm512_undefined_ps (-Wmaybe-uninitialized).
  const __m512 d = _mm512_add_ps(_mm512_mul_ps(_mm512_maskz_sqrt_ps(k, v), inv), eps);
  store(a.p + i, _mm512_sub_ps(load(a.p + i), _mm512_div_ps(_mm512_mul_ps(step, m), d)));
}

// The scalar loop's operations, 16 lanes at a time; fp-contract off keeps the multiplies and adds
// separate (a fused multiply-add rounds once and would change the bits).
[[gnu::target("avx512f"), gnu::optimize("fp-contract=off")]] void update_avx512(const AdamArrays& a, int64_t i0,
                                                                                int64_t i1) {
  const __m512 b1 = _mm512_set1_ps(a.beta1), c1 = _mm512_set1_ps(1.0f - a.beta1);
  const __m512 b2 = _mm512_set1_ps(a.beta2), c2 = _mm512_set1_ps(1.0f - a.beta2);
  const __m512 inv = _mm512_set1_ps(a.inv_sqrt_bc2), eps = _mm512_set1_ps(a.eps), step = _mm512_set1_ps(a.step_size);
  int64_t i = i0;
  for (; i + 16 <= i1; i += 16) update16<false>(a, i, __mmask16(0xFFFF), b1, c1, b2, c2, inv, eps, step);
  if (i < i1) update16<true>(a, i, tile::mask16(i1 - i), b1, c1, b2, c2, inv, eps, step);
}

// Elements [e0, e1) of all arrays laid end to end.
void update_range(const std::vector<AdamArrays>& arrays, int64_t e0, int64_t e1, bool vector) {
  int64_t start = 0;
  for (const AdamArrays& a : arrays) {
    const int64_t i0 = std::max<int64_t>(e0 - start, 0), i1 = std::min<int64_t>(e1 - start, a.n);
    if (i0 < i1) (vector ? update_avx512 : update_scalar)(a, i0, i1);
    start += a.n;
    if (start >= e1) break;
  }
}

}  // namespace

void adam_update(const std::vector<AdamArrays>& arrays, int threads) {
  int64_t total = 0;
  for (const AdamArrays& a : arrays) total += a.n;
  const bool vector = avx512();
  const int nt = int(std::clamp<int64_t>(total / kGrain, 1, std::max(1, threads)));
  if (nt == 1) return update_range(arrays, 0, total, vector);
#pragma omp parallel num_threads(nt)
  {
    const int t = omp_get_thread_num(), n = omp_get_num_threads();
    // Even shares, at multiples of 16 elements of the arrays laid end to end.
    const int64_t blocks = (total + 15) / 16;
    update_range(arrays, std::min(total, blocks * t / n * 16), std::min(total, blocks * (t + 1) / n * 16), vector);
  }
}

}  // namespace fvl::kernels

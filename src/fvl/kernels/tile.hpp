#pragma once
// The C tile of the micro-kernels (gemm.cpp's fp32 one, gemm_bf16.cpp's bf16 one): R rows of 32
// columns of fp32, two AVX-512 registers a row, started as gemm()'s `mode` says and stored
// masked to the panel's nv valid columns; and the masks of partial vectors, which the kernels' other
// loops use at their tails. Internal to the kernels.

#include <immintrin.h>

#include <cstdint>

namespace fvl::kernels::tile {

/// The mask of a vector's first n lanes (n <= 0: none, n >= 16: all).
inline __mmask16 mask16(int64_t n) { return n >= 16 ? __mmask16(0xFFFF) : n <= 0 ? __mmask16(0) : __mmask16((1u << n) - 1); }

/// The masks of a panel's two halves for nv valid columns (0 .. 32).
inline void masks(int nv, __mmask16& m0, __mmask16& m1) {
  m0 = mask16(nv);
  m1 = mask16(nv - 16);
}

/// mode 0: zeros; 1: C itself (accumulate); 2: the bias row in every row.
template <int R>
[[gnu::target("avx512f"), gnu::always_inline]] inline void start(__m512 (&c0)[R], __m512 (&c1)[R], int mode,
                                                                  const float* c, int64_t ldc, const float* bias,
                                                                  __mmask16 m0, __mmask16 m1) {
  if (mode == 1) {
#pragma GCC unroll 8
    for (int r = 0; r < R; ++r) {
      c0[r] = _mm512_maskz_loadu_ps(m0, c + r * ldc);
      c1[r] = _mm512_maskz_loadu_ps(m1, c + r * ldc + 16);
    }
  } else if (mode == 2) {
    const __m512 b0 = _mm512_maskz_loadu_ps(m0, bias), b1 = _mm512_maskz_loadu_ps(m1, bias + 16);
#pragma GCC unroll 8
    for (int r = 0; r < R; ++r) c0[r] = b0, c1[r] = b1;
  } else {
#pragma GCC unroll 8
    for (int r = 0; r < R; ++r) c0[r] = _mm512_setzero_ps(), c1[r] = _mm512_setzero_ps();
  }
}

template <int R>
[[gnu::target("avx512f"), gnu::always_inline]] inline void store(const __m512 (&c0)[R], const __m512 (&c1)[R], float* c,
                                                                  int64_t ldc, __mmask16 m0, __mmask16 m1) {
#pragma GCC unroll 8
  for (int r = 0; r < R; ++r) {
    _mm512_mask_storeu_ps(c + r * ldc, m0, c0[r]);
    _mm512_mask_storeu_ps(c + r * ldc + 16, m1, c1[r]);
  }
}

}  // namespace fvl::kernels::tile

// The bf16 path of gemm.hpp: B packed as bf16 pairs, A rounded to them block by block, and an
// 8 x 32 micro-kernel on `vdpbf16ps` (AVX512-BF16), which multiplies 16 pairs of bf16 and adds
// both products to 16 fp32 accumulators: 32 multiply-adds per instruction, twice vfmadd231ps's.
//
// Layouts (a "word" is 32 bits holding two bf16, the lower one of the even k):
//   B  panels [ceil(N / 32)][K2][32] words, K2 = ceil(K / 2), word (k2, j) = (B(2k2, n), B(2k2+1, n))
//   A  per block of up to kMBlock rows: row-major [rows][K2] words (A's rows contiguous), or, for A
//      read transposed (the weight-gradient products), groups of 8 rows [group][K2][8]
// An odd K is padded with a zero bf16. Rounding is to nearest even (vcvtneps2bf16), as PyTorch's
// bf16 conversion.
#include <immintrin.h>
#include <omp.h>

#include <algorithm>
#include <cstring>
#include <vector>

#include "fvl/kernels/gemm.hpp"
#include "fvl/kernels/tile.hpp"

namespace fvl::kernels::detail {
namespace {

constexpr int64_t kRows = 8;      // rows of C per micro-kernel call
constexpr int64_t kMBlock = 128;  // rows of A converted at once and kept in L2 across the panels

int64_t pairs_of(int64_t k) { return (k + 1) / 2; }
int64_t panel_count(int64_t n) { return (n + kPanel - 1) / kPanel; }

// 16 floats to 16 bf16 in the low halves of 16 words.
[[gnu::target("avx512f,avx512bw,avx512vl,avx512bf16")]] inline __m512i bf16_low(__m512 x) {
  // The maskz forms: GCC 12's unmasked ones start from _mm512_undefined_epi32 (-Wmaybe-uninitialized).
  return _mm512_maskz_cvtepu16_epi32(0xFFFF, (__m256i)_mm512_cvtneps_pbh(x));
}

// Words (lo[i], hi[i]) for 16 lanes: the pairs of two rows of k.
[[gnu::target("avx512f,avx512bw,avx512vl,avx512bf16")]] inline __m512i interleave(__m512 lo, __m512 hi) {
  return _mm512_or_si512(bf16_low(lo), _mm512_maskz_slli_epi32(0xFFFF, bf16_low(hi), 16));
}

using tile::mask16;

// 16 floats at p: a plain load where the vector is whole (masked loads cost more), else the
// lanes of m.
[[gnu::target("avx512f")]] inline __m512 load16(bool whole, __mmask16 m, const float* p) {
  return whole ? _mm512_loadu_ps(p) : _mm512_maskz_loadu_ps(m, p);
}

// One row of K floats as K2 words of consecutive pairs.
[[gnu::target("avx512f,avx512bw,avx512vl,avx512bf16")]] void row_to_pairs(const float* src, int64_t K, uint32_t* dst) {
  int64_t k = 0;
  for (; k + 32 <= K; k += 32) {
    const __m512bh w = _mm512_cvtne2ps_pbh(_mm512_loadu_ps(src + k + 16), _mm512_loadu_ps(src + k));
    _mm512_storeu_si512(dst + k / 2, (__m512i)w);
  }
  if (k < K) {
    const __m512 lo = _mm512_maskz_loadu_ps(mask16(K - k), src + k);
    const __m512 hi = _mm512_maskz_loadu_ps(mask16(K - k - 16), src + k + 16);
    const __m512i w = (__m512i)_mm512_cvtne2ps_pbh(hi, lo);
    _mm512_mask_storeu_epi32(dst + k / 2, mask16(pairs_of(K - k)), w);
  }
}

// ---- Packing B --------------------------------------------------------------------------------
[[gnu::target("avx512f,avx512bw,avx512vl,avx512bf16")]] void pack_panel_rows(const Rows<float>& rows, int64_t K,
                                                                              int64_t n0, int64_t nv, uint32_t* dst) {
  const __mmask16 m0 = mask16(nv), m1 = mask16(nv - 16);
  const bool whole = nv == kPanel;
  for (int64_t k2 = 0; k2 < pairs_of(K); ++k2) {
    const float* r0 = rows.row(2 * k2) + n0;
    const bool odd = 2 * k2 + 1 < K;
    const float* r1 = odd ? rows.row(2 * k2 + 1) + n0 : nullptr;
    const __m512 z = _mm512_setzero_ps();
    const __m512 a0 = load16(whole, m0, r0), a1 = load16(whole, m1, r0 + 16);
    const __m512 b0 = odd ? load16(whole, m0, r1) : z, b1 = odd ? load16(whole, m1, r1 + 16) : z;
    _mm512_store_si512(dst + k2 * kPanel, interleave(a0, b0));
    _mm512_store_si512(dst + k2 * kPanel + 16, interleave(a1, b1));
  }
}

void pack_panel_transposed(const Rows<float>& rows, int64_t K, int64_t n0, int64_t nv, uint32_t* dst,
                           std::vector<uint32_t>& row_words) {
  const int64_t K2 = pairs_of(K);
  row_words.resize(size_t(K2));
  for (int64_t j = 0; j < kPanel; ++j) {
    if (j < nv) {
      row_to_pairs(rows.row(n0 + j), K, row_words.data());
      for (int64_t k2 = 0; k2 < K2; ++k2) dst[k2 * kPanel + j] = row_words[size_t(k2)];
    } else {
      for (int64_t k2 = 0; k2 < K2; ++k2) dst[k2 * kPanel + j] = 0;
    }
  }
}

// ---- A, block by block --------------------------------------------------------------------------
// Rows m0 .. m0 + rows of A (acs == 1: row m at a + m * ars) as [rows][K2] words.
void convert_rows(const float* a, int64_t ars, int64_t m0, int64_t rows, int64_t K, uint32_t* dst) {
  const int64_t K2 = pairs_of(K);
  for (int64_t r = 0; r < rows; ++r) row_to_pairs(a + (m0 + r) * ars, K, dst + r * K2);
}

// A read transposed (ars == 1: A(m, k) = a[k * acs + m]) as [group][K2][8] words, rows past the
// block's zero.
[[gnu::target("avx512f,avx512bw,avx512vl,avx512bf16")]] void convert_transposed(const float* a, int64_t acs, int64_t m0,
                                                                                 int64_t rows, int64_t K, uint32_t* dst) {
  const int64_t K2 = pairs_of(K);
  for (int64_t g2 = 0; g2 < rows; g2 += 16) {  // two groups of 8 rows per vector
    const __mmask16 m = mask16(rows - g2);
    const bool whole = rows - g2 >= 16;
    for (int64_t k2 = 0; k2 < K2; ++k2) {
      const __m512 lo = load16(whole, m, a + 2 * k2 * acs + m0 + g2);
      const __m512 hi = 2 * k2 + 1 < K ? load16(whole, m, a + (2 * k2 + 1) * acs + m0 + g2) : _mm512_setzero_ps();
      const __m512i w = interleave(lo, hi);
      uint32_t* d = dst + (g2 / kRows) * K2 * kRows + k2 * kRows;
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(d), _mm512_maskz_extracti64x4_epi64(0xFF, w, 0));
      if (rows - g2 > kRows) _mm256_storeu_si256(reinterpret_cast<__m256i*>(d + K2 * kRows), _mm512_maskz_extracti64x4_epi64(0xFF, w, 1));
    }
  }
}

// ---- Micro-kernel: C[R, nv] = init + A[R, 2 K2] * panel[2 K2, 32] ------------------------------
// mode: 0 = zero, 1 = accumulate into C, 2 = bias row. AT: A in groups ([K2][8] words), else rows
// of K2 words.
template <int R, bool AT>
[[gnu::target("avx512f,avx512bw,avx512vl,avx512bf16")]] void micro(int64_t K2, const uint32_t* a, const uint32_t* bp,
                                                                    float* c, int64_t ldc, int nv, int mode,
                                                                    const float* bias) {
  __mmask16 m0, m1;
  tile::masks(nv, m0, m1);
  __m512 c0[R], c1[R];
  tile::start<R>(c0, c1, mode, c, ldc, bias, m0, m1);
  const auto a_at = [a, K2](int r, int64_t k2) -> int { return int(AT ? a[k2 * kRows + r] : a[r * K2 + k2]); };
  int64_t k2 = 0;
  if constexpr (!AT && R <= 2) {
    // Few rows (one or two tracks online): the accumulators' latency, not the loads, would bound
    // the loop, so even and odd pairs accumulate separately.
    __m512 d0[R], d1[R];
#pragma GCC unroll 8
    for (int r = 0; r < R; ++r) d0[r] = _mm512_setzero_ps(), d1[r] = _mm512_setzero_ps();
    for (; k2 + 1 < K2; k2 += 2) {
      const __m512bh b0 = (__m512bh)_mm512_load_si512(bp + k2 * kPanel), b1 = (__m512bh)_mm512_load_si512(bp + k2 * kPanel + 16);
      const __m512bh e0 = (__m512bh)_mm512_load_si512(bp + (k2 + 1) * kPanel),
                     e1 = (__m512bh)_mm512_load_si512(bp + (k2 + 1) * kPanel + 16);
#pragma GCC unroll 8
      for (int r = 0; r < R; ++r) {
        const __m512bh av = (__m512bh)_mm512_set1_epi32(a_at(r, k2)), aw = (__m512bh)_mm512_set1_epi32(a_at(r, k2 + 1));
        c0[r] = _mm512_dpbf16_ps(c0[r], av, b0);
        c1[r] = _mm512_dpbf16_ps(c1[r], av, b1);
        d0[r] = _mm512_dpbf16_ps(d0[r], aw, e0);
        d1[r] = _mm512_dpbf16_ps(d1[r], aw, e1);
      }
    }
#pragma GCC unroll 8
    for (int r = 0; r < R; ++r) c0[r] = _mm512_add_ps(c0[r], d0[r]), c1[r] = _mm512_add_ps(c1[r], d1[r]);
  }
  // Every pair of k from k2 on (the odd last one of the paired loop above).
  for (; k2 < K2; ++k2) {
    const __m512bh b0 = (__m512bh)_mm512_load_si512(bp + k2 * kPanel), b1 = (__m512bh)_mm512_load_si512(bp + k2 * kPanel + 16);
#pragma GCC unroll 8
    for (int r = 0; r < R; ++r) {
      const __m512bh av = (__m512bh)_mm512_set1_epi32(a_at(r, k2));
      c0[r] = _mm512_dpbf16_ps(c0[r], av, b0);
      c1[r] = _mm512_dpbf16_ps(c1[r], av, b1);
    }
  }
  tile::store<R>(c0, c1, c, ldc, m0, m1);
}

template <bool AT>
void micro_any(int64_t rows, int64_t K2, const uint32_t* a, const uint32_t* bp, float* c, int64_t ldc, int nv,
               int mode, const float* bias) {
  switch (rows) {
    case 8: return micro<8, AT>(K2, a, bp, c, ldc, nv, mode, bias);
    case 7: return micro<7, AT>(K2, a, bp, c, ldc, nv, mode, bias);
    case 6: return micro<6, AT>(K2, a, bp, c, ldc, nv, mode, bias);
    case 5: return micro<5, AT>(K2, a, bp, c, ldc, nv, mode, bias);
    case 4: return micro<4, AT>(K2, a, bp, c, ldc, nv, mode, bias);
    case 3: return micro<3, AT>(K2, a, bp, c, ldc, nv, mode, bias);
    case 2: return micro<2, AT>(K2, a, bp, c, ldc, nv, mode, bias);
    default: return micro<1, AT>(K2, a, bp, c, ldc, nv, mode, bias);
  }
}

template <bool AT>
void gemm_blocks(int64_t M, const float* a, int64_t ars, int64_t acs, const PackedB<float>& b, float* c, int64_t ldc,
                 int mode, const float* bias, int64_t n0, int64_t n1) {
  const int64_t K = b.K(), K2 = pairs_of(K);
  const uint32_t* panels = b.bf16_pairs();
  thread_local std::vector<uint32_t> a_words;
  for (int64_t mb = 0; mb < M; mb += kMBlock) {
    const int64_t rows = std::min(M, mb + kMBlock) - mb;
    a_words.resize(size_t((rows + kRows - 1) / kRows * kRows * K2));
    if constexpr (AT)
      convert_transposed(a, acs, mb, rows, K, a_words.data());
    else
      convert_rows(a, ars, mb, rows, K, a_words.data());
    for (int64_t p = n0 / kPanel; p * kPanel < n1; ++p) {
      const int nv = int(std::min(kPanel, n1 - p * kPanel));
      const uint32_t* bp = panels + p * K2 * kPanel;
      const float* bias_p = bias ? bias + p * kPanel : nullptr;
      for (int64_t m = 0; m < rows; m += kRows)
        micro_any<AT>(std::min(kRows, rows - m), K2, a_words.data() + m * K2, bp, c + (mb + m) * ldc + p * kPanel, ldc,
                      nv, mode, bias_p);
    }
  }
}

}  // namespace

torch::Tensor pack_bf16(const Rows<float>& rows, int64_t K, int64_t N, bool transposed, int threads) {
  const int64_t K2 = pairs_of(K), panels = panel_count(N);
  torch::Tensor buffer = scratch({panels * K2 * kPanel * 2}, torch::kBFloat16);  // two bf16 per word
  uint32_t* out = static_cast<uint32_t*>(buffer.data_ptr());
#pragma omp parallel num_threads(std::max(1, threads)) if (threads > 1)
  {
    std::vector<uint32_t> row_words;
#pragma omp for schedule(static)
    for (int64_t p = 0; p < panels; ++p) {
      const int64_t nv = std::min(kPanel, N - p * kPanel);
      uint32_t* dst = out + p * K2 * kPanel;
      if (transposed)
        pack_panel_transposed(rows, K, p * kPanel, nv, dst, row_words);
      else
        pack_panel_rows(rows, K, p * kPanel, nv, dst);
    }
  }
  return buffer;
}

void gemm_bf16(int64_t M, const float* a, int64_t ars, int64_t acs, const PackedB<float>& b, float* c, int64_t ldc,
               int mode, const float* bias, int64_t n0, int64_t n1) {
  if (acs == 1) return gemm_blocks<false>(M, a, ars, acs, b, c, ldc, mode, bias, n0, n1);
  gemm_blocks<true>(M, a, ars, acs, b, c, ldc, mode, bias, n0, n1);
}

}  // namespace fvl::kernels::detail

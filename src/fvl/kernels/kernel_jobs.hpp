#pragma once
// Work lists of the fused kernels (gru_kernels.cpp, conv_kernels.cpp): independent products and
// column sums, each split by columns at panel boundaries, run together on the compute threads.
// Internal to the kernels.

#include <omp.h>

#include <algorithm>
#include <cstdint>
#include <functional>
#include <memory>
#include <type_traits>
#include <utility>
#include <vector>

#include "fvl/kernels/gemm.hpp"

namespace fvl::kernels {

using Jobs = std::vector<std::function<void()>>;

inline void run_jobs(const Jobs& jobs, int threads) {
  const int nt = std::min<int>(threads, int(jobs.size()));
  if (nt <= 1) {
    for (const auto& j : jobs) j();
    return;
  }
#pragma omp parallel for num_threads(nt) schedule(dynamic, 1)
  for (size_t i = 0; i < jobs.size(); ++i) jobs[i]();
}

/// B from one matrix stored as rows of `ld` elements at `data`: B(k, n) = row k's n-th
/// (transposed false) or row n's k-th (true).
template <class T>
std::shared_ptr<const PackedB<T>> pack_matrix(const T* data, int64_t ld, int64_t K, int64_t N, bool transposed,
                                              int threads, Precision precision) {
  auto p = std::make_shared<PackedB<T>>();
  Rows<T> r;
  r.first = data;
  r.ld = ld;
  if (transposed)
    p->pack_transposed(r, K, N, threads, precision);
  else
    p->pack_rows(r, K, N, threads, precision);
  return p;
}

/// Column ranges [n0, n1) of N in `parts` pieces at panel boundaries.
inline std::vector<std::pair<int64_t, int64_t>> column_parts(int64_t N, int parts) {
  const int64_t panels = (N + kPanel - 1) / kPanel;
  parts = int(std::clamp<int64_t>(parts, 1, std::max<int64_t>(panels, 1)));
  std::vector<std::pair<int64_t, int64_t>> out;
  for (int p = 0; p < parts; ++p) {
    const int64_t n0 = std::min(N, panels * p / parts * kPanel), n1 = std::min(N, panels * (p + 1) / parts * kPanel);
    if (n1 > n0) out.push_back({n0, n1});
  }
  return out;
}

/// Row ranges [m0, m1) of M in `parts` pieces at multiples of 8 rows (the micro-kernels' height,
/// so a row's arithmetic is the same as in one call over all of M).
inline std::vector<std::pair<int64_t, int64_t>> row_parts(int64_t M, int parts) {
  const int64_t groups = (M + 7) / 8;
  parts = int(std::clamp<int64_t>(parts, 1, std::max<int64_t>(groups, 1)));
  std::vector<std::pair<int64_t, int64_t>> out;
  for (int p = 0; p < parts; ++p) {
    const int64_t m0 = std::min(M, groups * p / parts * 8), m1 = std::min(M, groups * (p + 1) / parts * 8);
    if (m1 > m0) out.push_back({m0, m1});
  }
  return out;
}

/// C = init + A B (gemm()'s arguments) split into jobs: by rows of C when A is tall and gemm()
/// copies A block by block (rounded to bf16, or read transposed: a job then copies only its own
/// rows; split by columns, every job copied all of A) or B has fewer panels than `parts`; else by
/// columns (each job streams only its part of B).
template <class T>
void add_gemm_jobs(Jobs& jobs, int parts, int64_t M, const T* a, int64_t ars, int64_t acs,
                   std::shared_ptr<const PackedB<T>> b, T* c, int64_t ldc, bool accumulate = false,
                   const T* bias = nullptr) {
  const bool copies_a = b->bf16() || (b->packed() && acs != 1);
  if (M >= 64 * parts && (copies_a || (b->N() + kPanel - 1) / kPanel < parts)) {
    for (auto [m0, m1] : row_parts(M, parts))
      jobs.push_back([=] { gemm<T>(m1 - m0, a + m0 * ars, ars, acs, *b, c + m0 * ldc, ldc, accumulate, bias); });
    return;
  }
  for (auto [n0, n1] : column_parts(b->N(), parts))
    jobs.push_back([=] { gemm<T>(M, a, ars, acs, *b, c, ldc, accumulate, bias, n0, n1); });
}

namespace detail {
// gemm.cpp: out[j] for j in [c0, c1) with AVX-512, the rows added in the same order as below
// (so the same bits).
void colsum_avx512(const float* x, int64_t rows, int64_t ld, int64_t c0, int64_t c1, float* out);
}  // namespace detail

/// out[j] = sum over rows of x[r * ld + j], the rows added in order.
template <class T>
void add_colsum_jobs(Jobs& jobs, int parts, const T* x, int64_t rows, int64_t cols, int64_t ld, T* out) {
  for (auto [c0, c1] : column_parts(cols, parts))
    jobs.push_back([=] {
      if constexpr (std::is_same_v<T, float>) {
        if (avx512()) return detail::colsum_avx512(x, rows, ld, c0, c1, out);
      }
      std::fill(out + c0, out + c1, T(0));
      for (int64_t r = 0; r < rows; ++r) {
        const T* xr = x + r * ld;
#pragma omp simd
        for (int64_t j = c0; j < c1; ++j) out[j] += xr[j];
      }
    });
}

}  // namespace fvl::kernels

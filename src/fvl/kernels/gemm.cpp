#include "fvl/kernels/gemm.hpp"
#include "fvl/kernels/kernel_jobs.hpp"
#include "fvl/kernels/tile.hpp"

#include <cpuid.h>
#include <immintrin.h>
#include <malloc.h>
#include <omp.h>

#include <algorithm>
#include <atomic>
#include <mutex>
#include <vector>
#include <cstdlib>
#include <cstring>
#include <limits>

#include <ATen/Parallel.h>

namespace fvl::kernels {


bool avx512_supported() {
  static const bool supported = [] {
    __builtin_cpu_init();
    const bool cpu = __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq");
    const char* off = std::getenv("FVL_NO_AVX512");
    return cpu && !(off && off[0] == '1');
  }();
  return supported;
}

namespace {
std::atomic<bool>& avx512_flag() {
  static std::atomic<bool> on = avx512_supported();
  return on;
}
}  // namespace

bool avx512() { return avx512_flag().load(std::memory_order_relaxed); }

void set_avx512(bool enabled) { avx512_flag() = enabled && avx512_supported(); }

bool bf16_supported() {
  static const bool supported = [] {
    __builtin_cpu_init();
    // GCC 12's __builtin_cpu_supports does not know avx512bf16: CPUID leaf 7, sub-leaf 1, EAX bit 5.
    unsigned eax = 0, ebx = 0, ecx = 0, edx = 0;
    const bool leaf = __get_cpuid_count(7, 1, &eax, &ebx, &ecx, &edx) != 0;
    const bool cpu = leaf && (eax >> 5 & 1u) && __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512vl");
    const char* off = std::getenv("FVL_NO_AVX512_BF16");
    return avx512_supported() && cpu && !(off && off[0] == '1');
  }();
  return supported;
}

namespace {
std::atomic<bool>& bf16_flag() {
  static std::atomic<bool> on = bf16_supported();
  return on;
}
}  // namespace

bool bf16() { return avx512() && bf16_flag().load(std::memory_order_relaxed); }

void set_bf16(bool enabled) { bf16_flag() = enabled && bf16_supported(); }

Precision effective(Precision asked) { return asked == Precision::Bf16 && bf16() ? Precision::Bf16 : Precision::Fp32; }

namespace {
struct Pool {
  std::mutex mutex;
  std::vector<torch::Tensor> blocks;  // 1-D, one dtype each
};
Pool& pool() {
  static Pool p;
  return p;
}
}  // namespace

torch::Tensor scratch(c10::IntArrayRef shape, c10::ScalarType dtype) {
  int64_t n = 1;
  for (auto d : shape) n *= d;
  auto& p = pool();
  torch::Tensor block;
  {
    std::lock_guard<std::mutex> lock(p.mutex);
    int64_t best = -1;
    for (size_t i = 0; i < p.blocks.size(); ++i) {
      const auto& b = p.blocks[i];
      // Free when the pool's own handle is the storage's only user; the smallest that fits.
      if (b.scalar_type() == dtype && b.numel() >= n && b.storage().use_count() == 1 &&
          (best < 0 || b.numel() < p.blocks[best].numel()))
        best = int64_t(i);
    }
    if (best >= 0) {
      block = p.blocks[best];
    } else {
      c10::InferenceMode normal(false);  // blocks may be saved for backward later
      block = torch::empty({std::max<int64_t>(n, 1)}, torch::TensorOptions().dtype(dtype));
      p.blocks.push_back(block);
    }
  }
  return block.slice(0, 0, n).view(shape);
}

void release_scratch() {
  auto& p = pool();
  std::lock_guard<std::mutex> lock(p.mutex);
  std::erase_if(p.blocks, [](const torch::Tensor& b) { return b.storage().use_count() == 1; });
}

void keep_freed_memory() {
  ::mallopt(M_MMAP_THRESHOLD, 32 << 20);  // glibc's upper limit for the threshold
  ::mallopt(M_TRIM_THRESHOLD, std::numeric_limits<int>::max());
  ::mallopt(M_TOP_PAD, 64 << 20);
}

int kernel_threads() { return omp_in_parallel() ? 1 : std::max(1, at::get_num_threads()); }

namespace {

constexpr int64_t kRows = 8;     // rows of C per micro-kernel call
constexpr int64_t kMBlock = 128; // rows of A kept in L2 across the panels of a large product

int64_t panel_count(int64_t n) { return (n + kPanel - 1) / kPanel; }

// --- AVX-512 micro-kernel: C[R, nv] = init + A[R, K] * panel[K, 32] -----------------------------
// mode: 0 = zero, 1 = accumulate into C, 2 = bias row. AT: A is accessed transposed (ars == 1).
template <int R, bool AT>
__attribute__((target("avx512f"))) void micro(int64_t K, const float* a, int64_t ars, int64_t acs,
                                               const float* bp, float* c, int64_t ldc, int nv,
                                               int mode, const float* bias) {
  __mmask16 m0, m1;
  tile::masks(nv, m0, m1);
  __m512 c0[R], c1[R];
  tile::start<R>(c0, c1, mode, c, ldc, bias, m0, m1);
  if constexpr (!AT && R <= 2) {
    // Few rows (a batch of 1 or 2 tracks): the accumulators' FMA latency, not the loads, would
    // bound the loop, so odd and even k accumulate separately.
    const float* ar[R];
#pragma GCC unroll 8
    for (int r = 0; r < R; ++r) ar[r] = a + r * ars;
    __m512 d0[R], d1[R];
#pragma GCC unroll 8
    for (int r = 0; r < R; ++r) d0[r] = _mm512_setzero_ps(), d1[r] = _mm512_setzero_ps();
    int64_t k = 0;
    for (; k + 1 < K; k += 2) {
      const __m512 b0 = _mm512_load_ps(bp + k * kPanel), b1 = _mm512_load_ps(bp + k * kPanel + 16);
      const __m512 e0 = _mm512_load_ps(bp + (k + 1) * kPanel), e1 = _mm512_load_ps(bp + (k + 1) * kPanel + 16);
#pragma GCC unroll 8
      for (int r = 0; r < R; ++r) {
        const __m512 av = _mm512_set1_ps(ar[r][k]), aw = _mm512_set1_ps(ar[r][k + 1]);
        c0[r] = _mm512_fmadd_ps(av, b0, c0[r]);
        c1[r] = _mm512_fmadd_ps(av, b1, c1[r]);
        d0[r] = _mm512_fmadd_ps(aw, e0, d0[r]);
        d1[r] = _mm512_fmadd_ps(aw, e1, d1[r]);
      }
    }
    for (; k < K; ++k) {
      const __m512 b0 = _mm512_load_ps(bp + k * kPanel), b1 = _mm512_load_ps(bp + k * kPanel + 16);
#pragma GCC unroll 8
      for (int r = 0; r < R; ++r) {
        const __m512 av = _mm512_set1_ps(ar[r][k]);
        c0[r] = _mm512_fmadd_ps(av, b0, c0[r]);
        c1[r] = _mm512_fmadd_ps(av, b1, c1[r]);
      }
    }
#pragma GCC unroll 8
    for (int r = 0; r < R; ++r) c0[r] = _mm512_add_ps(c0[r], d0[r]), c1[r] = _mm512_add_ps(c1[r], d1[r]);
  } else if constexpr (!AT) {
    const float* ar[R];
#pragma GCC unroll 8
    for (int r = 0; r < R; ++r) ar[r] = a + r * ars;
    for (int64_t k = 0; k < K; ++k) {
      const __m512 b0 = _mm512_load_ps(bp + k * kPanel), b1 = _mm512_load_ps(bp + k * kPanel + 16);
#pragma GCC unroll 8
      for (int r = 0; r < R; ++r) {
        const __m512 av = _mm512_set1_ps(ar[r][k]);
        c0[r] = _mm512_fmadd_ps(av, b0, c0[r]);
        c1[r] = _mm512_fmadd_ps(av, b1, c1[r]);
      }
    }
  } else {
    for (int64_t k = 0; k < K; ++k) {
      const float* ak = a + k * acs;
      const __m512 b0 = _mm512_load_ps(bp + k * kPanel), b1 = _mm512_load_ps(bp + k * kPanel + 16);
#pragma GCC unroll 8
      for (int r = 0; r < R; ++r) {
        const __m512 av = _mm512_set1_ps(ak[r]);
        c0[r] = _mm512_fmadd_ps(av, b0, c0[r]);
        c1[r] = _mm512_fmadd_ps(av, b1, c1[r]);
      }
    }
  }
  tile::store<R>(c0, c1, c, ldc, m0, m1);
}

template <bool AT>
void micro_any(int64_t rows, int64_t K, const float* a, int64_t ars, int64_t acs, const float* bp,
               float* c, int64_t ldc, int nv, int mode, const float* bias) {
  switch (rows) {
    case 8: return micro<8, AT>(K, a, ars, acs, bp, c, ldc, nv, mode, bias);
    case 7: return micro<7, AT>(K, a, ars, acs, bp, c, ldc, nv, mode, bias);
    case 6: return micro<6, AT>(K, a, ars, acs, bp, c, ldc, nv, mode, bias);
    case 5: return micro<5, AT>(K, a, ars, acs, bp, c, ldc, nv, mode, bias);
    case 4: return micro<4, AT>(K, a, ars, acs, bp, c, ldc, nv, mode, bias);
    case 3: return micro<3, AT>(K, a, ars, acs, bp, c, ldc, nv, mode, bias);
    case 2: return micro<2, AT>(K, a, ars, acs, bp, c, ldc, nv, mode, bias);
    default: return micro<1, AT>(K, a, ars, acs, bp, c, ldc, nv, mode, bias);
  }
}

template <bool AT>
void gemm_avx512(int64_t M, const float* a, int64_t ars, int64_t acs, const PackedB<float>& b,
                 float* c, int64_t ldc, int mode, const float* bias, int64_t n0, int64_t n1) {
  const int64_t K = b.K();
  const float* panels = b.panels();
  // A read transposed (the weight-gradient products dG^T X) strides by a whole row of dG per k:
  // copy each block of rows to groups of 8 rows, [group][k][8], read once per block.
  thread_local std::vector<float> a_packed;
  for (int64_t mb = 0; mb < M; mb += kMBlock) {
    const int64_t me = std::min(M, mb + kMBlock);
    const float* ablock = a + mb * ars;
    int64_t brs = ars, bcs = acs, group_stride = kRows * ars;
    if constexpr (AT) {
      const int64_t rows = me - mb, groups = (rows + kRows - 1) / kRows;
      a_packed.resize(size_t(groups * K * kRows));
      float* dst = a_packed.data();
      const int64_t full = rows / kRows, rest = rows % kRows;
      for (int64_t k = 0; k < K; ++k) {
        const float* src = a + k * acs + mb;
        for (int64_t g = 0; g < full; ++g) std::memcpy(dst + g * K * kRows + k * kRows, src + g * kRows, sizeof(float) * kRows);
        if (rest) std::memcpy(dst + full * K * kRows + k * kRows, src + full * kRows, sizeof(float) * rest);
      }
      ablock = dst;
      brs = 1;
      bcs = kRows;
      group_stride = K * kRows;
    }
    for (int64_t p = n0 / kPanel; p * kPanel < n1; ++p) {
      const int nv = int(std::min(kPanel, n1 - p * kPanel));
      const float* bp = panels + p * K * kPanel;
      const float* bias_p = bias ? bias + p * kPanel : nullptr;
      for (int64_t m = mb; m < me; m += kRows) {
        const float* am = ablock + (m - mb) / kRows * group_stride;
        micro_any<AT>(std::min(kRows, me - m), K, am, brs, bcs, bp, c + m * ldc + p * kPanel, ldc, nv,
                      mode, bias_p);
      }
    }
  }
}

// Through torch's mm (and so its BLAS) on views of the raw buffers.
template <class T>
void gemm_blas(int64_t M, const T* a, int64_t ars, int64_t acs, const PackedB<T>& b, T* c,
               int64_t ldc, bool accumulate, const T* bias, int64_t n0, int64_t n1) {
  const int64_t K = b.K(), n = n1 - n0;
  const auto opt = torch::TensorOptions().dtype(c10::CppTypeToScalarType<T>::value);
  auto A = torch::from_blob(const_cast<T*>(a), {M, K}, {ars, acs}, opt);
  auto B = b.blas_trans()
               ? torch::from_blob(const_cast<T*>(b.blas()) + n0 * b.blas_ld(), {K, n}, {1, b.blas_ld()}, opt)
               : torch::from_blob(const_cast<T*>(b.blas()) + n0, {K, n}, {b.blas_ld(), 1}, opt);
  auto C = torch::from_blob(c + n0, {M, n}, {ldc, 1}, opt);
  torch::NoGradGuard no_grad;
  if (accumulate) {
    C.addmm_(A, B);
  } else if (bias) {
    C.copy_(torch::from_blob(const_cast<T*>(bias) + n0, {1, n}, opt).expand({M, n}));
    C.addmm_(A, B);
  } else {
    C.copy_(torch::mm(A, B));
  }
}

template <class T>
void pack_impl(torch::Tensor& buffer, const Rows<T>& rows, int64_t K, int64_t N, bool transposed,
               int threads) {
  buffer = scratch({panel_count(N) * K * kPanel}, c10::CppTypeToScalarType<T>::value);
  T* out = buffer.data_ptr<T>();
  const int64_t panels = panel_count(N);
#pragma omp parallel for num_threads(std::max(1, threads)) schedule(static) if (threads > 1)
  for (int64_t p = 0; p < panels; ++p) {
    T* dst = out + p * K * kPanel;
    const int64_t nv = std::min(kPanel, N - p * kPanel);
    if (!transposed) {
      for (int64_t k = 0; k < K; ++k) {
        const T* src = rows.row(k) + p * kPanel;
        std::memcpy(dst + k * kPanel, src, sizeof(T) * nv);
        std::fill(dst + k * kPanel + nv, dst + (k + 1) * kPanel, T(0));
      }
    } else {
      for (int64_t j = 0; j < kPanel; ++j) {
        if (j < nv) {
          const T* src = rows.row(p * kPanel + j);
          for (int64_t k = 0; k < K; ++k) dst[k * kPanel + j] = src[k];
        } else {
          for (int64_t k = 0; k < K; ++k) dst[k * kPanel + j] = T(0);
        }
      }
    }
  }
}

}  // namespace

namespace detail {

// Four vectors of columns per pass over the rows: independent sums, one add each per row. Masked
// loads only for a partial strip (on every row they cost more than the adds).
__attribute__((target("avx512f"))) void colsum_avx512(const float* x, int64_t rows, int64_t ld, int64_t c0,
                                                       int64_t c1, float* out) {
  int64_t j = c0;
  for (; j + 64 <= c1; j += 64) {
    __m512 s[4] = {_mm512_setzero_ps(), _mm512_setzero_ps(), _mm512_setzero_ps(), _mm512_setzero_ps()};
    for (int64_t r = 0; r < rows; ++r) {
      const float* xr = x + r * ld + j;
#pragma GCC unroll 4
      for (int v = 0; v < 4; ++v) s[v] = _mm512_add_ps(s[v], _mm512_loadu_ps(xr + 16 * v));
    }
    for (int v = 0; v < 4; ++v) _mm512_storeu_ps(out + j + 16 * v, s[v]);
  }
  for (; j < c1; j += 16) {
    const __mmask16 m = tile::mask16(c1 - j);
    __m512 s = _mm512_setzero_ps();
    for (int64_t r = 0; r < rows; ++r) s = _mm512_add_ps(s, _mm512_maskz_loadu_ps(m, x + r * ld + j));
    _mm512_mask_storeu_ps(out + j, m, s);
  }
}

}  // namespace detail

template <class T>
void PackedB<T>::pack_rows(const Rows<T>& rows, int64_t K, int64_t N, int threads, Precision precision) {
  K_ = K;
  N_ = N;
  blas_trans_ = false;
  packed_ = std::is_same_v<T, float> && avx512();
  bf16_ = std::is_same_v<T, float> && effective(precision) == Precision::Bf16;
  if constexpr (std::is_same_v<T, float>) {
    if (bf16_) return void(buffer_ = detail::pack_bf16(rows, K, N, false, threads));
  }
  if (packed_) return pack_impl(buffer_, rows, K, N, false, threads);
  if (rows.second == nullptr || rows.split >= K) {
    blas_ = rows.first;
    blas_ld_ = rows.ld;
    return;
  }
  buffer_ = scratch({K, N}, c10::CppTypeToScalarType<T>::value);
  T* out = buffer_.data_ptr<T>();
  for (int64_t k = 0; k < K; ++k) std::memcpy(out + k * N, rows.row(k), sizeof(T) * N);
  blas_ = out;
  blas_ld_ = N;
}

template <class T>
void PackedB<T>::pack_transposed(const Rows<T>& rows, int64_t K, int64_t N, int threads, Precision precision) {
  K_ = K;
  N_ = N;
  blas_trans_ = true;
  packed_ = std::is_same_v<T, float> && avx512();
  bf16_ = std::is_same_v<T, float> && effective(precision) == Precision::Bf16;
  if constexpr (std::is_same_v<T, float>) {
    if (bf16_) return void(buffer_ = detail::pack_bf16(rows, K, N, true, threads));
  }
  if (packed_) return pack_impl(buffer_, rows, K, N, true, threads);
  if (rows.second == nullptr || rows.split >= N) {
    blas_ = rows.first;
    blas_ld_ = rows.ld;
    return;
  }
  buffer_ = scratch({N, K}, c10::CppTypeToScalarType<T>::value);
  T* out = buffer_.data_ptr<T>();
  for (int64_t n = 0; n < N; ++n) std::memcpy(out + n * K, rows.row(n), sizeof(T) * K);
  blas_ = out;
  blas_ld_ = K;
}

template <class T>
void gemm(int64_t M, const T* a, int64_t ars, int64_t acs, const PackedB<T>& b, T* c, int64_t ldc,
          bool accumulate, const T* bias, int64_t n0, int64_t n1) {
  if (n1 < 0) n1 = b.N();
  if (M <= 0 || n1 <= n0) return;
  if constexpr (std::is_same_v<T, float>) {
    if (b.bf16()) return detail::gemm_bf16(M, a, ars, acs, b, c, ldc, accumulate ? 1 : bias ? 2 : 0, bias, n0, n1);
    if (b.packed()) {
      const int mode = accumulate ? 1 : bias ? 2 : 0;
      if (acs == 1)
        return gemm_avx512<false>(M, a, ars, acs, b, c, ldc, mode, bias, n0, n1);
      return gemm_avx512<true>(M, a, ars, acs, b, c, ldc, mode, bias, n0, n1);
    }
  }
  gemm_blas(M, a, ars, acs, b, c, ldc, accumulate, bias, n0, n1);
}

template class PackedB<float>;
template class PackedB<double>;
template void gemm<float>(int64_t, const float*, int64_t, int64_t, const PackedB<float>&, float*,
                          int64_t, bool, const float*, int64_t, int64_t);
template void gemm<double>(int64_t, const double*, int64_t, int64_t, const PackedB<double>&,
                           double*, int64_t, bool, const double*, int64_t, int64_t);

}  // namespace fvl::kernels

#pragma once
// The matrix products of the fused GRU kernels (gru_kernels.hpp): C = A B with B packed once and
// reused for every time step.
//
// Why not BLAS: the machine this was tuned on (AMD EPYC, AVX-512) runs Debian's OpenBLAS 0.3.21
// with its Haswell (AVX2) kernels, about 80-90 GFLOP/s per core at our shapes
// (64 x 512 x 1536), half of what the core's AVX-512 units do. The micro-kernel here computes an
// 8 x 32 block of C with 16 AVX-512 accumulators, broadcasting A and streaming B from panels of
// 32 columns (contiguous, zero padded, so no cache-set conflicts for power-of-two leading
// dimensions), and measured 180-210 GFLOP/s per core at the GRU shapes.
// Without AVX-512 (checked at run time), or for double, the same calls go to the BLAS that torch
// uses (torch::mm on views of the buffers), so results are correct everywhere and fast where it matters.
//
// Mixed precision (Precision::Bf16, gemm_bf16.cpp): where the CPU has AVX512-BF16, B is packed
// as bf16 pairs and A converted to them on the fly (round to nearest even), and `vdpbf16ps` does
// 32 multiply-adds per instruction into fp32 accumulators: twice the fp32 FMA's arithmetic. C, the
// bias and every accumulation stay fp32, as PyTorch's CPU autocast computes its matmuls (it then
// rounds the result to bf16; this keeps it in fp32). Elsewhere the same calls run in fp32.
//
// All functions here are single-threaded; callers split work across threads (by rows of C for
// the recurrences, by column panels for the large products).

#include <cstdint>

#include <torch/torch.h>

#include "fvl/kernels/precision.hpp"

namespace fvl::kernels {

/// Whether the AVX-512 micro-kernels run (chosen at run time: the library is compiled for
/// baseline x86-64, only the kernels carry target attributes).
bool avx512();
/// Turns the AVX-512 path off (or back on where it is supported); for tests and benchmarks.
/// Operands packed before keep the layout they were packed with (gemm() follows it; the
/// WeightCache repacks).
void set_avx512(bool enabled);
/// Whether the AVX-512 path may run at all: the CPU has AVX-512F and DQ, and FVL_NO_AVX512 is
/// not 1 in the environment (which makes the process behave as on a CPU without them).
bool avx512_supported();


/// Whether the bf16 micro-kernels may run at all: the AVX-512 path may (avx512_supported()), the
/// CPU has AVX512-BF16 (cpuid), and FVL_NO_AVX512_BF16 is not 1 in the environment (which makes
/// the process behave as on a CPU without it).
bool bf16_supported();
/// Whether they run now: bf16_supported(), not switched off by set_bf16(false), and the AVX-512
/// path on (set_avx512).
bool bf16();
/// Turns the bf16 path off (or back on where it is supported); for tests and benchmarks.
void set_bf16(bool enabled);
/// The precision that runs when `asked` is: Bf16 where bf16() is on, else Fp32.
Precision effective(Precision asked);

/// The arithmetic peak of `threads` threads at once, measured (peak.cpp): GFLOP/s of
/// vfmadd231ps (Fp32) or vdpbf16ps (Bf16) loops, 2 flop per multiply-add, the best of three
/// rounds of about 0.1 s each; 0 where the instruction is not available.
double measure_peak_gflops(Precision precision, int threads);

/// Columns of B per panel; splits of one product across threads happen at multiples of this.
inline constexpr int64_t kPanel = 32;

/// The source of a K x N operand B given as the rows of up to two stacked matrices (for
/// [W_Y; W_hh] without concatenating them): row i < split is first + i * ld, else
/// second + (i - split) * ld.
template <class T>
struct Rows {
  const T* first = nullptr;
  const T* second = nullptr;
  int64_t split = INT64_MAX;
  int64_t ld = 0;
  const T* row(int64_t i) const { return i < split ? first + i * ld : second + (i - split) * ld; }
};

/// B packed for the micro-kernel (float with AVX-512: fp32 panels, or bf16 pairs when asked and
/// bf16() is on) or kept as a BLAS operand (otherwise). The source must outlive the PackedB on the
/// BLAS path (it is referenced, not copied, unless it is two stacked matrices).
template <class T>
class PackedB {
 public:
  /// B(k, n) = rows.row(k)[n]: B is the stacked matrices themselves (K rows of N).
  void pack_rows(const Rows<T>& rows, int64_t K, int64_t N, int threads = 1,
                 Precision precision = Precision::Fp32);
  /// B(k, n) = rows.row(n)[k]: B is the transpose of the stacked matrices (N rows of K), e.g.
  /// W^T of a torch weight W [out, in] for x W^T.
  void pack_transposed(const Rows<T>& rows, int64_t K, int64_t N, int threads = 1,
                       Precision precision = Precision::Fp32);

  int64_t K() const { return K_; }
  int64_t N() const { return N_; }
  bool empty() const { return N_ == 0; }

  // For gemm(): the panels, or the BLAS view.
  bool packed() const { return packed_; }
  /// Packed as bf16 pairs: panels [ceil(N / kPanel)][ceil(K / 2)][kPanel] of 32-bit words, each
  /// (B(2k, n), B(2k + 1, n)) (bf16_pairs()); gemm() rounds A to bf16 to match.
  bool bf16() const { return bf16_; }
  const uint32_t* bf16_pairs() const { return static_cast<const uint32_t*>(buffer_.data_ptr()); }
  const T* panels() const { return buffer_.template data_ptr<T>(); }
  const T* blas() const { return blas_; }
  int64_t blas_ld() const { return blas_ld_; }
  bool blas_trans() const { return blas_trans_; }

 private:
  torch::Tensor buffer_;       // panels [ceil(N / kPanel)][K][kPanel], or the stacked copy
  const T* blas_ = nullptr;    // BLAS path: B(k, n) = blas_[trans ? n * ld + k : k * ld + n]
  int64_t blas_ld_ = 0;
  bool blas_trans_ = false;
  bool packed_ = false;
  bool bf16_ = false;
  int64_t K_ = 0, N_ = 0;
};

/// C[M, n0:n1] = init + A B[:, n0:n1], with A(m, k) = a[m * ars + k * acs] (acs == 1: rows of A
/// contiguous; otherwise ars must be 1), C row-major with leading dimension ldc, and init = C
/// when accumulating, else the bias row broadcast (bias != nullptr, indexed by column) or 0.
/// n0 is a multiple of kPanel; n1 = -1 means N.
template <class T>
void gemm(int64_t M, const T* a, int64_t ars, int64_t acs, const PackedB<T>& b, T* c, int64_t ldc,
          bool accumulate, const T* bias = nullptr, int64_t n0 = 0, int64_t n1 = -1);

namespace detail {
// gemm_bf16.cpp: the bf16 packing and product behind PackedB and gemm().
torch::Tensor pack_bf16(const Rows<float>& rows, int64_t K, int64_t N, bool transposed, int threads);
void gemm_bf16(int64_t M, const float* a, int64_t ars, int64_t acs, const PackedB<float>& b, float* c,
               int64_t ldc, int mode, const float* bias, int64_t n0, int64_t n1);
}  // namespace detail

/// Memory for the kernels' buffers, reused across calls: a block is free again once no tensor
/// refers to it. Fresh pages cost a page fault each (expensive under a hypervisor: a quarter of
/// a training step before this pool), so buffers come from here rather than torch::empty.
/// The tensors are ordinary (not inference) tensors, contiguous, uninitialised. Thread-safe.
torch::Tensor scratch(c10::IntArrayRef shape, c10::ScalarType dtype);
/// Frees the pool's blocks that no tensor uses.
void release_scratch();

/// Keeps freed memory in the process for reuse instead of returning it to the OS at each free
/// (glibc mallopt: no mmap below 32 MB, no trimming). Tensors of a training step (gradients,
/// optimizer temporaries) are then recycled instead of page-faulted in again: training at the
/// paper's shapes went from 77 to 155 samples/s on one thread with it (`fvl bench train`).
/// Process-wide; the fvl command line calls it once for every command.
void keep_freed_memory();

/// The threads the kernels use: torch's intra-op count (fvl::configure_threads), 1 when called
/// inside a parallel region.
int kernel_threads();

}  // namespace fvl::kernels

#include "fvl/kernels/linear_kernels.hpp"

#include <immintrin.h>
#include <omp.h>

#include <algorithm>

#include "fvl/kernels/gemm.hpp"
#include "fvl/kernels/kernel_jobs.hpp"
#include "fvl/kernels/tile.hpp"

namespace fvl::gru {

namespace {

using kernels::PackedB;
using kernels::Precision;
using torch::Tensor;
using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

// Below this many elements an elementwise pass runs on one thread.
constexpr int64_t kGrain = 1 << 15;

Tensor buf(c10::IntArrayRef shape, const Tensor& like) { return kernels::scratch(shape, like.scalar_type()); }

// out[i] = keep[i] <= 0 ? 0 : x[i] for i in [i0, i1): the ReLU (keep = x) and its backward
// (keep = y, x = dy); a NaN passes, as through torch::relu. Written out for AVX-512: GCC leaves
// the plain loop scalar and branching, which mispredicts on half of a ReLU's elements. Masked
// loads and stores only at the tail.
[[gnu::target("avx512f")]] void relu_mask_avx512(const float* keep, const float* x, float* out, int64_t i0, int64_t i1) {
  const __m512 zero = _mm512_setzero_ps();
  int64_t i = i0;
  for (; i + 16 <= i1; i += 16) {
    const __mmask16 pass = _mm512_cmp_ps_mask(_mm512_loadu_ps(keep + i), zero, _CMP_NLE_UQ);
    _mm512_storeu_ps(out + i, _mm512_maskz_mov_ps(pass, _mm512_loadu_ps(x + i)));
  }
  if (i < i1) {
    const __mmask16 k = kernels::tile::mask16(i1 - i);
    const __mmask16 pass = _mm512_mask_cmp_ps_mask(k, _mm512_maskz_loadu_ps(k, keep + i), zero, _CMP_NLE_UQ);
    _mm512_mask_storeu_ps(out + i, k, _mm512_maskz_loadu_ps(pass, x + i));
  }
}

template <class T>
void relu_mask(const T* keep, const T* x, T* out, int64_t n, int threads) {
  const int nt = int(std::clamp<int64_t>(n / kGrain, 1, std::max(1, threads)));
#pragma omp parallel num_threads(nt) if (nt > 1)
  {
    const int t = omp_get_thread_num(), parts = omp_get_num_threads();
    const int64_t i0 = n * t / parts;
    int64_t i1 = n * (t + 1) / parts;
    if constexpr (std::is_same_v<T, float>) {
      if (kernels::avx512()) {
        relu_mask_avx512(keep, x, out, i0, i1);
        i1 = i0;  // done
      }
    }
    for (int64_t i = i0; i < i1; ++i) out[i] = keep[i] <= T(0) ? T(0) : x[i];
  }
}

template <class T>
struct LinearFn : torch::autograd::Function<LinearFn<T>> {
  static Tensor run(AutogradContext* ctx, const Tensor& x_in, const Tensor& w, const Tensor& b, bool relu,
                    WeightCache* cache, Precision precision) {
    const int64_t in = w.size(1), out = w.size(0);
    const Tensor x = x_in.contiguous().view({-1, in});
    const int64_t M = x.size(0);
    const int threads = kernels::kernel_threads();
    std::vector<int64_t> shape = x_in.sizes().vec();
    shape.back() = out;
    Tensor y = buf(shape, x);  // [..., out], written as [M, out]
    std::shared_ptr<const PackedB<T>> wt;
    if constexpr (std::is_same_v<T, float>) {
      if (cache) wt = cache->get(w, {}, true, precision);
    }
    if (!wt) wt = kernels::pack_matrix<T>(w.template data_ptr<T>(), in, in, out, true, threads, precision);
    kernels::Jobs jobs;
    kernels::add_gemm_jobs<T>(jobs, threads, M, x.template data_ptr<T>(), in, 1, wt, y.template data_ptr<T>(), out,
                              false, b.template data_ptr<T>());
    kernels::run_jobs(jobs, threads);
    if (relu) {
      T* p = y.template data_ptr<T>();
      relu_mask<T>(p, p, p, M * out, threads);
    }
    if (ctx) {
      ctx->save_for_backward({w, y});  // y is the output: saved as one (no reference cycle)
      ctx->saved_data["x"] = x;
      ctx->saved_data["x_sizes"] = x_in.sizes().vec();
      ctx->saved_data["relu"] = relu;
      ctx->saved_data["bf16"] = precision == Precision::Bf16;
    }
    return y;
  }

  static variable_list forward(AutogradContext* ctx, const Tensor& x, const Tensor& w, const Tensor& b, bool relu,
                               WeightCache* cache, Precision precision) {
    return {run(ctx, x, w, b, relu, cache, precision)};
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad_out) {
    const auto saved = ctx->get_saved_variables();
    const Tensor w = saved[0], y = saved[1], x = ctx->saved_data["x"].toTensor();
    const bool relu = ctx->saved_data["relu"].toBool();
    const Precision precision = ctx->saved_data["bf16"].toBool() ? Precision::Bf16 : Precision::Fp32;
    const int64_t M = x.size(0), in = x.size(1), out = w.size(0);
    const int threads = kernels::kernel_threads();
    const bool need_dx = ctx->needs_input_grad(0);  // not for a layer on the data
    Tensor dx = need_dx ? buf({M, in}, x) : Tensor(), dw = buf({out, in}, x), db = buf({out}, x);
    if (M == 0 || !grad_out[0].defined()) {
      if (need_dx) dx.zero_();
      dw.zero_();
      db.zero_();
    } else {
      Tensor dz = grad_out[0].contiguous().view({M, out});
      if (relu) {
        Tensor masked = buf({M, out}, x);
        relu_mask<T>(y.template data_ptr<T>(), dz.template data_ptr<T>(), masked.template data_ptr<T>(), M * out,
                     threads);
        dz = masked;
      }
      const T* dz_p = dz.template data_ptr<T>();
      kernels::Jobs jobs;
      if (need_dx) {
        auto wr = kernels::pack_matrix<T>(w.template data_ptr<T>(), in, out, in, false, threads, precision);
        kernels::add_gemm_jobs<T>(jobs, threads, M, dz_p, out, 1, wr, dx.template data_ptr<T>(), in);  // dz W
      }
      auto xr = kernels::pack_matrix<T>(x.template data_ptr<T>(), in, M, in, false, threads, precision);
      kernels::add_gemm_jobs<T>(jobs, threads, out, dz_p, 1, out, xr, dw.template data_ptr<T>(), in);  // dz^T x
      kernels::add_colsum_jobs<T>(jobs, threads, dz_p, M, out, out, db.template data_ptr<T>());
      kernels::run_jobs(jobs, threads);
    }
    if (need_dx) dx = dx.view(ctx->saved_data["x_sizes"].toIntVector());  // the input's shape
    return {dx, dw, db, Tensor(), Tensor(), Tensor()};
  }
};

}  // namespace

Tensor linear(const Tensor& x, const Tensor& w, const Tensor& b, bool relu, WeightCache* cache, Precision precision) {
  TORCH_CHECK(x.scalar_type() == torch::kFloat || x.scalar_type() == torch::kDouble,
              "gru::linear: x must be float32 or float64");
  TORCH_CHECK(x.device().is_cpu() && w.scalar_type() == x.scalar_type() && b.scalar_type() == x.scalar_type(),
              "gru::linear: x, W and b must share a dtype, on the CPU");
  TORCH_CHECK(w.dim() == 2 && w.is_contiguous() && b.dim() == 1 && b.is_contiguous() && b.size(0) == w.size(0) &&
                  x.dim() >= 1 && x.size(-1) == w.size(1),
              "gru::linear: W must be [out, in], b [out] (contiguous) and x [..., in]");
  const bool grad = torch::GradMode::is_enabled() && (x.requires_grad() || w.requires_grad() || b.requires_grad());
  if (x.scalar_type() == torch::kDouble) {
    if (grad) return LinearFn<double>::apply(x, w, b, relu, nullptr, Precision::Fp32)[0];
    return LinearFn<double>::run(nullptr, x, w, b, relu, nullptr, Precision::Fp32);
  }
  if (grad) return LinearFn<float>::apply(x, w, b, relu, cache, precision)[0];
  return LinearFn<float>::run(nullptr, x, w, b, relu, cache, precision);
}

}  // namespace fvl::gru

#include "fvl/kernels/conv_kernels.hpp"

#include <omp.h>

#include <cstring>

#include "fvl/kernels/kernel_jobs.hpp"

namespace fvl::conv {

using kernels::PackedB;
using kernels::Precision;
using torch::Tensor;
using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

namespace {

Tensor buf(c10::IntArrayRef shape, const Tensor& like) { return kernels::scratch(shape, like.scalar_type()); }

// Row (b, t) of the result: frames t .. t + k - 1 of x [B, L, C] side by side, t < L - k + 1.
template <class T>
void im2col(const T* x, int64_t B, int64_t L, int64_t C, int64_t k, T* out, int threads) {
  const int64_t rows = L - k + 1;
#pragma omp parallel for num_threads(threads) schedule(static) if (threads > 1)
  for (int64_t b = 0; b < B; ++b)
    for (int64_t t = 0; t < rows; ++t) std::memcpy(out + (b * rows + t) * k * C, x + (b * L + t) * C, sizeof(T) * k * C);
}

// The adjoint: y [B, rows + k - 1, C] = the sum of row (b, t)'s k blocks into frames t .. t + k - 1,
// plus the bias (when given) in every frame.
template <class T>
void col2im(const T* z, int64_t B, int64_t rows, int64_t C, int64_t k, const T* bias, T* y, int threads) {
  const int64_t L = rows + k - 1;
#pragma omp parallel for num_threads(threads) schedule(static) if (threads > 1)
  for (int64_t b = 0; b < B; ++b) {
    for (int64_t s = 0; s < L; ++s) {
      T* __restrict ys = y + (b * L + s) * C;
      if (bias)
        std::memcpy(ys, bias, sizeof(T) * C);
      else
        std::memset(ys, 0, sizeof(T) * C);
      // Frame s gathers block j of row t = s - j.
      for (int64_t j = std::max<int64_t>(0, s - rows + 1); j <= std::min(s, k - 1); ++j) {
        const T* __restrict zr = z + ((b * rows + s - j) * k + j) * C;
#pragma omp simd
        for (int64_t c = 0; c < C; ++c) ys[c] += zr[c];
      }
    }
  }
}

// The weight as the rows of the product's B: [Cout][k][Cin] for Conv1d (B = its transpose),
// [Cin][k][Cout] for ConvTranspose1d; both are torch's layout with the last two axes swapped.
Tensor product_weight(const Tensor& weight) { return weight.permute({0, 2, 1}).contiguous(); }

struct Shapes {
  int64_t B, L, Cin, Cout, k, Lout;
};

Shapes shapes_of(const Tensor& x, const Tensor& weight, bool transposed) {
  TORCH_CHECK(x.dim() == 3 && weight.dim() == 3, "conv1d: x must be [B, L, C] and the weight 3-d");
  Shapes s{x.size(0), x.size(1), x.size(2), transposed ? weight.size(1) : weight.size(0), weight.size(2), 0};
  TORCH_CHECK(weight.size(transposed ? 0 : 1) == s.Cin, "conv1d: the weight does not match the input channels");
  s.Lout = output_length(s.L, s.k, transposed);
  TORCH_CHECK(s.Lout >= 1, "conv1d: ", s.L, " frames are fewer than the kernel's ", s.k);
  return s;
}

template <class T>
struct ConvFn : torch::autograd::Function<ConvFn<T>> {
  // Conv1d: saves im2col(x); ConvTranspose1d: saves x.
  static Tensor run(AutogradContext* ctx, const Tensor& x_in, const Tensor& weight, const Tensor& bias,
                    bool transposed, Precision precision) {
    const Shapes s = shapes_of(x_in, weight, transposed);
    const int threads = kernels::kernel_threads();
    const Tensor x = x_in.contiguous(), w = product_weight(weight);
    const Tensor b = bias.numel() > 0 ? bias.contiguous() : Tensor();
    const T* bias_p = b.defined() ? b.template data_ptr<T>() : nullptr;
    Tensor y = buf({s.B, s.Lout, s.Cout}, x);
    kernels::Jobs jobs;
    if (!transposed) {
      const int64_t K = s.k * s.Cin, M = s.B * s.Lout;
      Tensor cols = buf({M, K}, x);
      im2col(x.template data_ptr<T>(), s.B, s.L, s.Cin, s.k, cols.template data_ptr<T>(), threads);
      auto wc = kernels::pack_matrix<T>(w.template data_ptr<T>(), K, K, s.Cout, true, threads, precision);
      kernels::add_gemm_jobs<T>(jobs, threads, M, cols.template data_ptr<T>(), K, 1, wc, y.template data_ptr<T>(),
                                s.Cout, false, bias_p);
      kernels::run_jobs(jobs, threads);
      if (ctx) ctx->saved_data["x"] = cols;
    } else {
      const int64_t N = s.k * s.Cout, M = s.B * s.L;
      Tensor z = buf({M, N}, x);
      auto wt = kernels::pack_matrix<T>(w.template data_ptr<T>(), N, s.Cin, N, false, threads, precision);
      kernels::add_gemm_jobs<T>(jobs, threads, M, x.template data_ptr<T>(), s.Cin, 1, wt, z.template data_ptr<T>(), N);
      kernels::run_jobs(jobs, threads);
      col2im(z.template data_ptr<T>(), s.B, s.L, s.Cout, s.k, bias_p, y.template data_ptr<T>(), threads);
      if (ctx) ctx->saved_data["x"] = x;
    }
    if (ctx) {
      ctx->saved_data["w"] = w;
      ctx->saved_data["shape"] = std::vector<int64_t>{s.B, s.L, s.Cin, s.Cout, s.k};
      ctx->saved_data["transposed"] = transposed;
      ctx->saved_data["bf16"] = precision == Precision::Bf16;
      ctx->saved_data["bias"] = b.defined();
    }
    return y;
  }

  static variable_list forward(AutogradContext* ctx, const Tensor& x, const Tensor& weight, const Tensor& bias,
                               bool transposed, Precision precision) {
    return {run(ctx, x, weight, bias, transposed, precision)};
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad_out) {
    const auto shape = ctx->saved_data["shape"].toIntVector();
    const int64_t B = shape[0], L = shape[1], Cin = shape[2], Cout = shape[3], k = shape[4];
    const bool transposed = ctx->saved_data["transposed"].toBool(), has_bias = ctx->saved_data["bias"].toBool();
    const Precision precision = ctx->saved_data["bf16"].toBool() ? Precision::Bf16 : Precision::Fp32;
    const Tensor saved = ctx->saved_data["x"].toTensor(), w = ctx->saved_data["w"].toTensor();
    const int threads = kernels::kernel_threads();
    const int64_t Lout = output_length(L, k, transposed);
    const Tensor dy = grad_out[0].defined() ? grad_out[0].contiguous() : buf({B, Lout, Cout}, saved).zero_();
    const T* dy_p = dy.template data_ptr<T>();
    const bool need_dx = ctx->needs_input_grad(0);  // not for a network's first layer
    Tensor dx = need_dx ? buf({B, L, Cin}, saved) : Tensor(), dwp = buf({transposed ? Cin : Cout, k * (transposed ? Cout : Cin)}, saved);
    Tensor db = has_bias ? buf({Cout}, saved) : Tensor();
    kernels::Jobs jobs;
    if (has_bias) kernels::add_colsum_jobs<T>(jobs, threads, dy_p, B * Lout, Cout, Cout, db.template data_ptr<T>());
    if (!transposed) {
      // dX = col2im(dY Wc^T), dWc^T = dY^T im2col(X).
      const int64_t K = k * Cin, M = B * Lout;
      Tensor dcols = buf({M, K}, saved);
      auto wc = kernels::pack_matrix<T>(w.template data_ptr<T>(), K, Cout, K, false, threads, precision);
      auto cols = kernels::pack_matrix<T>(saved.template data_ptr<T>(), K, M, K, false, threads, precision);
      if (need_dx) kernels::add_gemm_jobs<T>(jobs, threads, M, dy_p, Cout, 1, wc, dcols.template data_ptr<T>(), K);
      kernels::add_gemm_jobs<T>(jobs, threads, Cout, dy_p, 1, Cout, cols, dwp.template data_ptr<T>(), K);
      kernels::run_jobs(jobs, threads);
      if (need_dx)
        col2im(dcols.template data_ptr<T>(), B, Lout, Cin, k, static_cast<const T*>(nullptr), dx.template data_ptr<T>(),
               threads);
    } else {
      // dX = im2col(dY) Wt^T, dWt = X^T im2col(dY).
      const int64_t N = k * Cout, M = B * L;
      Tensor dcols = buf({M, N}, saved);
      im2col(dy_p, B, Lout, Cout, k, dcols.template data_ptr<T>(), threads);
      auto wt = kernels::pack_matrix<T>(w.template data_ptr<T>(), N, N, Cin, true, threads, precision);
      auto cols = kernels::pack_matrix<T>(dcols.template data_ptr<T>(), N, M, N, false, threads, precision);
      if (need_dx)
        kernels::add_gemm_jobs<T>(jobs, threads, M, dcols.template data_ptr<T>(), N, 1, wt, dx.template data_ptr<T>(), Cin);
      kernels::add_gemm_jobs<T>(jobs, threads, Cin, saved.template data_ptr<T>(), 1, Cin, cols, dwp.template data_ptr<T>(),
                                N);
      kernels::run_jobs(jobs, threads);
    }
    // Back to torch's weight layout: [Cout, Cin, k] or [Cin, Cout, k].
    const Tensor dw = dwp.view({dwp.size(0), k, dwp.size(1) / k}).permute({0, 2, 1}).contiguous();
    return {dx, dw, db, Tensor(), Tensor()};
  }
};

}  // namespace

Tensor conv1d(const Tensor& x, const Tensor& weight, const Tensor& bias, bool transposed, Precision precision) {
  TORCH_CHECK(x.scalar_type() == torch::kFloat || x.scalar_type() == torch::kDouble,
              "conv1d: x must be float32 or float64");
  TORCH_CHECK(x.device().is_cpu() && weight.scalar_type() == x.scalar_type() &&
                  (!bias.defined() || bias.scalar_type() == x.scalar_type()),
              "conv1d: x, weight and bias must share a dtype, on the CPU");
  const bool grad = torch::GradMode::is_enabled() &&
                    (x.requires_grad() || weight.requires_grad() || (bias.defined() && bias.requires_grad()));
  // libtorch's Function::apply takes no undefined tensor: no bias is an empty one.
  const Tensor b = bias.defined() ? bias : torch::empty({0}, x.options());
  if (x.scalar_type() == torch::kDouble) {
    if (grad) return ConvFn<double>::apply(x, weight, b, transposed, Precision::Fp32)[0];
    return ConvFn<double>::run(nullptr, x, weight, b, transposed, Precision::Fp32);
  }
  if (grad) return ConvFn<float>::apply(x, weight, b, transposed, precision)[0];
  return ConvFn<float>::run(nullptr, x, weight, b, transposed, precision);
}

}  // namespace fvl::conv

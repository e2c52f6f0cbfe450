#pragma once
// Conv1D's convolutions as matrix products on the kernels of gemm.hpp, with a hand-written
// backward: the same function as torch::nn::Conv1d / ConvTranspose1d (stride 1, no padding, no
// dilation, one group), in channels-last layout [B, L, C] so that a window of k frames of one
// vector is k C contiguous floats.
//
//   Conv1d            y[b, t]   = bias + sum_j W_j x[b, t + j],   t < L - k + 1,  W [Cout, Cin, k]
//                     as  Y = im2col_k(X) Wc,     Wc [k Cin, Cout],  Wc[j Cin + c, o] = W[o, c, j]
//   ConvTranspose1d   y[b, s]   = bias + sum_{t + j = s} W_j^T x[b, t],  s < L + k - 1,  W [Cin, Cout, k]
//                     as  Y = col2im_k(X Wt),     Wt [Cin, k Cout],  Wt[c, j Cout + o] = W[c, o, j]
//
// where im2col_k stacks the k frames t .. t + k - 1 into one row and col2im_k adds row t's k
// blocks into frames t .. t + k - 1 (its adjoint). The backward of each is the other's forward
// pattern: dX = col2im(dY Wc^T) and dW from im2col(X)^T dY for the convolution, dX = im2col(dY) Wt^T
// and dW from X^T im2col(dY) for the transposed one, and the bias gradient is a column sum.
// Why: libtorch 1.13's CPU convolutions at these shapes (a few frames, hundreds of channels) ran
// at a few GFLOP/s and its transposed convolution on the slow reference path (`fvl bench
// conv1d`).
//
// `precision` Bf16 rounds the products' operands to bf16 (fp32 accumulation, gemm.hpp). Inputs
// float32 (float64 for the tests' gradient checks, on the BLAS path), CPU, contiguous.

#include <torch/torch.h>

#include "fvl/kernels/gemm.hpp"

namespace fvl::conv {

/// The output length of a layer of kernel k on L frames.
inline int64_t output_length(int64_t L, int64_t k, bool transposed) { return transposed ? L + k - 1 : L - k + 1; }

/// y [B, Lout, Cout] of x [B, L, Cin] (header comment); `weight` in torch's layout of the layer,
/// `bias` [Cout] or undefined. Differentiable through torch autograd when grad mode is on.
torch::Tensor conv1d(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias, bool transposed,
                     kernels::Precision precision = kernels::Precision::Fp32);

}  // namespace fvl::conv

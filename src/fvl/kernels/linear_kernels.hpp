#pragma once
// RNN-ED's fully connected layers (phi_X, phi_O, phi_e, phi_H: each followed by a ReLU) on the
// kernels of gemm.hpp, with a hand-written backward: the same function as
// relu(torch::nn::functional::linear(x, W, b)).
//
//   y = relu(x W^T + b),   backward:  dz = dy * [y > 0],  dx = dz W,  dW = dz^T x,  db = sum_rows dz
//
// Why: through libtorch these ran on OpenBLAS on the calling thread alone while the other
// kernel threads waited (phi_H is 64 x 512 x 512 at the paper's shapes, phi_O 640 x 50 x 512):
// about a twentieth of a bf16 training step. Here each product is split across the kernel
// threads like the GRU kernels' (kernel_jobs.hpp), and the ReLU, its mask and the bias gradient
// are fused passes.
//
// x float32 (float64 on the BLAS path, for the tests' gradient checks), CPU, [..., in];
// W [out, in] and b [out] contiguous. `precision` as in gemm.hpp (RNN-ED keeps these layers in
// fp32: their inputs are the boxes, the flow and the ego-motion themselves). `cache` (may be null)
// keeps W packed across calls while it is unchanged. Differentiable through torch autograd when
// grad mode is on.

#include <torch/torch.h>

#include "fvl/kernels/gru_kernels.hpp"

namespace fvl::gru {

/// relu(x W^T + b) (relu true) or x W^T + b, of shape [..., out].
torch::Tensor linear(const torch::Tensor& x, const torch::Tensor& w, const torch::Tensor& b, bool relu,
                     WeightCache* cache = nullptr, kernels::Precision precision = kernels::Precision::Fp32);

}  // namespace fvl::gru

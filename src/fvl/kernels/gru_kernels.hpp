#pragma once
// Fused GRU kernels for RNN-ED: the same function as a loop of torch::nn::GRUCell, with a
// hand-written backward, for training at the paper's shapes and for low-latency inference.
//
// What makes them fast (measured figures: `fvl bench`):
//  - the encoders' input projections x_t W_ih^T of all time steps are one matrix product;
//  - the decoder's two products of h, phi_Y's W_Y h and the GRU's W_hh h, are one product with
//    [W_Y; W_hh] (no concatenation: the packing reads both);
//  - the gate arithmetic (sigmoid, tanh, the update) is one vectorised pass per step, on
//    fast::exp (fast_math.hpp), saving r, z, n and W_hn h + b_hn for the backward;
//  - the backward runs the recurrence with one product per step (dh_{t-1} = dG_h W_hh, and in
//    the decoder [dphi_Y; dG_h] [W_Y; W_hh]), and accumulates every weight gradient in a single
//    product over all time steps afterwards;
//  - products run on the AVX-512 micro-kernel of gemm.hpp with weights packed once per call
//    (and, when they have not changed, kept packed across calls: see WeightCache);
//  - the two encoders run on separate threads; a single stream (the decoder, or the X-only
//    encoder) splits its batch rows across the threads; the weight-gradient products split
//    their columns. No allocation per time step.
//
// GRU convention (PyTorch's GRUCell, gates r, z, n):
//   r = s(x W_ir^T + b_ir + h W_hr^T + b_hr),  z = s(x W_iz^T + b_iz + h W_hz^T + b_hz)
//   n = tanh(x W_in^T + b_in + r * (h W_hn^T + b_hn)),   h' = (1 - z) * n + z * h
// (n = ReLU(...) with Activation::Relu)
// Inputs float32 (the fast path) or float64 (BLAS and libm, for the tests' gradient checks), CPU;
// weights contiguous. `precision` Bf16 (float32 inputs, where kernels::bf16() is on) rounds the
// operands of every matrix product, forward and backward, to bf16 and accumulates in fp32; the
// hidden states, gates and nonlinearities, gradients and weights stay fp32 (gemm.hpp). Differentiable through torch autograd when grad mode is on; with grad mode off
// (torch::NoGradGuard / InferenceMode) nothing is saved for backward.

#include <memory>
#include <mutex>
#include <vector>

#include <torch/torch.h>

#include "fvl/kernels/gemm.hpp"

namespace fvl::gru {

/// The candidate activation of n: tanh (PyTorch's GRUCell), or ReLU (the authors' Keras code,
/// GRU(activation='relu')); the gates r and z stay sigmoids.
enum class Activation { Tanh, Relu };

/// One GRU cell's parameters in torch::nn::GRUCell's layout: w_ih [3H, I], w_hh [3H, H].
struct Cell {
  torch::Tensor w_ih, b_ih, w_hh, b_hh;
};

/// Packed weights kept across calls while the parameters are unchanged (same tensor, same data,
/// same version counter: an optimizer step or a checkpoint load repacks). Thread-safe; an entry
/// in use stays valid while its shared_ptr is held.
class WeightCache {
 public:
  using Packed = std::shared_ptr<const kernels::PackedB<float>>;
  /// B = [a; b]^T (transposed) or [a; b] (rows) for contiguous float weights a and, optionally,
  /// b stacked under it (b undefined: a alone).
  Packed get(const torch::Tensor& a, const torch::Tensor& b, bool transposed,
             kernels::Precision precision = kernels::Precision::Fp32);
  void clear();

 private:
  struct Entry {
    torch::Tensor a_ref, b_ref;  // keep the weights (and so their identity) alive
    const void* a_impl = nullptr;
    const void* a_data = nullptr;
    int64_t a_version = -1;
    const void* b_impl = nullptr;
    const void* b_data = nullptr;
    int64_t b_version = -1;
    bool transposed = false;
    bool bf16 = false;  // packed as bf16 pairs (kept beside the fp32 packing of the same weight)
    Packed packed;
  };
  std::mutex mutex_;
  std::vector<Entry> entries_;
};

/// GRU encoders over whole sequences, one per stream s: from h0[s] [B, H], for t = 1 .. T,
/// h_t = GRU(u[s][:, t], h_{t-1}) with u[s] [B, T, I]; returns h_T per stream [B, H].
/// Streams must share B, T and H; they run concurrently. `cache` may be null.
std::vector<torch::Tensor> encoders(const std::vector<torch::Tensor>& u,
                                    const std::vector<torch::Tensor>& h0,
                                    const std::vector<Cell>& cells, WeightCache* cache = nullptr,
                                    Activation act = Activation::Tanh,
                                    kernels::Precision precision = kernels::Precision::Fp32);

/// The RNN-ED decoder: h_0 = H [B, H]; for i = 1 .. steps,
///   f_i = ReLU(h_{i-1} W_Y^T + b_Y), averaged with ue[:, i-1] when ue [B, steps, H] is defined,
///   h_i = GRU(f_i, h_{i-1});
/// returns h_1 .. h_steps as [B, steps, H]. `cache` may be null. With zero_first_input, f_1 takes
/// 0 in place of ReLU(h_0 W_Y^T + b_Y) (the authors' Keras decoder).
torch::Tensor decoder(const torch::Tensor& H, const torch::Tensor& ue, const torch::Tensor& w_y,
                      const torch::Tensor& b_y, const Cell& cell, int64_t steps,
                      WeightCache* cache = nullptr, Activation act = Activation::Tanh,
                      bool zero_first_input = false, kernels::Precision precision = kernels::Precision::Fp32);

}  // namespace fvl::gru

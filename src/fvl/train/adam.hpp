#pragma once
// Adam in one pass over all parameters: torch::optim::Adam's update (the same state, the same
// checkpoint format), with the moments, the bias corrections and the step fused into one
// vectorised loop (kernels/adam_kernel.hpp) instead of libtorch's eight tensor operations and two
// temporaries, which read and wrote the 5.3 M parameters of RNN-ED-XOE (hidden 512) about twenty
// times per training step (`fvl bench train` measures the step with either).
//
//   m = b1 m + (1 - b1) g,   v = b2 v + (1 - b2) g^2,
//   p -= lr / (1 - b1^t) * m / (sqrt(v) / sqrt(1 - b2^t) + eps)
//
// in float, as libtorch computes it for float parameters. Other settings (amsgrad, weight decay)
// and parameters that are not contiguous float tensors go through torch::optim::Adam::step.

#include <torch/torch.h>

namespace fvl {

class FusedAdam : public torch::optim::Adam {
 public:
  using torch::optim::Adam::Adam;
  torch::Tensor step(LossClosure closure = nullptr) override;
};

/// Clears every parameter's gradient (undefined, not zeros): the next backward then hands its
/// buffers over instead of adding them into zeros (Python's zero_grad(set_to_none=True)).
void clear_gradients(const std::vector<torch::Tensor>& parameters);

}  // namespace fvl

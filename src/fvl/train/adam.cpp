#include "fvl/train/adam.hpp"

#include <cmath>

#include "fvl/kernels/adam_kernel.hpp"
#include "fvl/kernels/gemm.hpp"

namespace fvl {

torch::Tensor FusedAdam::step(LossClosure closure) {
  for (const auto& group : param_groups()) {
    const auto& o = static_cast<const torch::optim::AdamOptions&>(group.options());
    if (o.amsgrad() || o.weight_decay() != 0) return torch::optim::Adam::step(std::move(closure));
    for (const auto& p : group.params())
      if (p.grad().defined() && !(p.scalar_type() == torch::kFloat && p.is_contiguous() && p.grad().is_contiguous() &&
                                  p.grad().scalar_type() == torch::kFloat && !p.grad().is_sparse()))
        return torch::optim::Adam::step(std::move(closure));
  }
  torch::NoGradGuard no_grad;
  torch::Tensor loss;
  if (closure) {
    at::AutoGradMode enable_grad(true);
    loss = closure();
  }
  std::vector<kernels::AdamArrays> arrays;
  std::vector<torch::Tensor> updated;
  for (auto& group : param_groups()) {
    const auto& o = static_cast<const torch::optim::AdamOptions&>(group.options());
    const double beta1 = std::get<0>(o.betas()), beta2 = std::get<1>(o.betas());
    for (auto& p : group.params()) {
      if (!p.grad().defined()) continue;
      const std::string key = c10::guts::to_string(p.unsafeGetTensorImpl());
      auto it = state_.find(key);
      if (it == state_.end()) {
        auto s = std::make_unique<torch::optim::AdamParamState>();
        s->step(0);
        s->exp_avg(torch::zeros_like(p, torch::MemoryFormat::Preserve));
        s->exp_avg_sq(torch::zeros_like(p, torch::MemoryFormat::Preserve));
        it = state_.emplace(key, std::move(s)).first;
      }
      auto& s = static_cast<torch::optim::AdamParamState&>(*it->second);
      s.step(s.step() + 1);
      const double bc1 = 1 - std::pow(beta1, double(s.step())), bc2 = 1 - std::pow(beta2, double(s.step()));
      arrays.push_back({p.data_ptr<float>(), p.grad().data_ptr<float>(), s.exp_avg().data_ptr<float>(),
                        s.exp_avg_sq().data_ptr<float>(), p.numel(), float(beta1), float(beta2),
                        float(1 / std::sqrt(bc2)), float(o.eps()), float(o.lr() / bc1)});
      updated.push_back(p);
    }
  }
  kernels::adam_update(arrays, kernels::kernel_threads());
  // As an in-place update: packed-weight caches see the change.
  for (auto& p : updated) p.unsafeGetTensorImpl()->bump_version();
  return loss;
}

void clear_gradients(const std::vector<torch::Tensor>& parameters) {
  for (auto p : parameters) p.mutable_grad() = torch::Tensor();
}

}  // namespace fvl

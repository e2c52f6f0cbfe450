#include "fvl/train/adam.hpp"

#include <omp.h>

#include <cmath>

#include <ATen/Parallel.h>

namespace fvl {

namespace {

// Elements per thread below which a parameter is updated on one thread.
constexpr int64_t kGrain = 1 << 15;

void update(float* __restrict p, const float* __restrict g, float* __restrict m, float* __restrict v, int64_t n,
            float b1, float b2, float inv_sqrt_bc2, float eps, float step_size) {
  const int threads = int(std::clamp<int64_t>(n / kGrain, 1, std::max(1, at::get_num_threads())));
#pragma omp parallel for simd num_threads(threads) schedule(static) if (threads > 1)
  for (int64_t i = 0; i < n; ++i) {
    const float gi = g[i];
    const float mi = m[i] * b1 + (1.0f - b1) * gi;
    const float vi = v[i] * b2 + (1.0f - b2) * gi * gi;
    m[i] = mi;
    v[i] = vi;
    p[i] -= step_size * mi / (std::sqrt(vi) * inv_sqrt_bc2 + eps);
  }
}

}  // namespace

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
      update(p.data_ptr<float>(), p.grad().data_ptr<float>(), s.exp_avg().data_ptr<float>(),
             s.exp_avg_sq().data_ptr<float>(), p.numel(), float(beta1), float(beta2), float(1 / std::sqrt(bc2)),
             float(o.eps()), float(o.lr() / bc1));
      p.unsafeGetTensorImpl()->bump_version();  // as an in-place update: packed-weight caches see the change
    }
  }
  return loss;
}

void clear_gradients(const std::vector<torch::Tensor>& parameters) {
  for (auto p : parameters) p.mutable_grad() = torch::Tensor();
}

}  // namespace fvl

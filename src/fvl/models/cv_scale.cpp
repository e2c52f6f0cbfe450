#include "fvl/models/cv_scale.hpp"

#include <torch/torch.h>

#include "fvl/core/error.hpp"
#include "fvl/models/registry.hpp"

namespace fvl {

torch::Tensor ConstVelocityScaleBaseline::predict(const WindowBatch& batch, int future) {
  const auto x = batch.past_boxes.to(torch::kFloat64);  // [B, tau, 4]
  const auto tau = x.size(1);
  if (tau < 2) throw InputError(name(), "needs at least 2 past frames");
  const auto size = x.narrow(2, 2, 2);
  if (!(size > 0).logical_and(size.isfinite()).all().item<bool>())
    throw InputError(name(), "a past box has a zero, negative or non-finite width or height");
  const auto first = x.select(1, 0).unsqueeze(1), last = x.select(1, -1).unsqueeze(1);  // [B, 1, 4]
  const auto i = torch::arange(1, future + 1, torch::kFloat64).view({1, future, 1});
  const auto centre = last.narrow(2, 0, 2) + i * (last.narrow(2, 0, 2) - first.narrow(2, 0, 2)) / double(tau - 1);
  const auto log_rate = (last.narrow(2, 2, 2).log() - first.narrow(2, 2, 2).log()) / double(tau - 1);
  const auto scale = last.narrow(2, 2, 2) * (i * log_rate).exp();
  return torch::cat({centre, scale}, 2).to(torch::kFloat32);
}

namespace {

class ConstVelocityScaleFamily : public ModelFamily {
 public:
  std::string kind() const override { return "cv_scale"; }
  std::string name() const override { return "CV-Scale"; }
  ModelRole role() const override { return ModelRole::Baseline; }
  int order() const override { return 15; }  // after the paper's baselines
  const std::vector<Member>& members() const override {
    static const std::vector<Member> m = {{"cvscale", "CV-Scale"}};
    return m;
  }
  std::shared_ptr<Predictor> make_baseline(std::size_t) const override {
    return std::make_shared<ConstVelocityScaleBaseline>();
  }
};

const RegisterModelFamily<ConstVelocityScaleFamily> cv_scale_registered;

}  // namespace

}  // namespace fvl

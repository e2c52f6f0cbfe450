#include "fvl/models/baselines.hpp"

#include <torch/torch.h>

#include "fvl/core/error.hpp"
#include "fvl/models/registry.hpp"

namespace fvl {
namespace {

/// Least-squares polynomial fit of degree `degree` of each coordinate over s = -(tau-1)..0:
/// returns the coefficients [B, degree+1, 4] (c0 + c1 s + c2 s^2). One small solve shared by all
/// windows, since the design matrix depends only on tau.
torch::Tensor polyfit_past(const torch::Tensor& past, int degree) {
  const auto tau = past.size(1);
  if (tau < degree + 1)
    throw InputError("", "a degree-" + std::to_string(degree) + " fit needs at least " + std::to_string(degree + 1) + " past frames");
  auto s = torch::arange(-(tau - 1), 1, torch::kFloat64);  // [tau]
  std::vector<torch::Tensor> cols;
  for (int d = 0; d <= degree; ++d) cols.push_back(s.pow(d));
  const auto A = torch::stack(cols, 1);                     // [tau, d+1]
  const auto pinv = torch::linalg::pinv(A);                 // [d+1, tau]
  return torch::matmul(pinv, past.to(torch::kFloat64));     // [B, d+1, 4]
}

}  // namespace

torch::Tensor LinearBaseline::predict(const WindowBatch& batch, int future) {
  const auto coef = polyfit_past(batch.past_boxes, 1);                       // [B, 2, 4]
  const auto i = torch::arange(1, future + 1, torch::kFloat64).view({1, future, 1});
  return (coef.select(1, 0).unsqueeze(1) + coef.select(1, 1).unsqueeze(1) * i).to(torch::kFloat32);
}

torch::Tensor ConstAccelBaseline::predict(const WindowBatch& batch, int future) {
  const auto x = batch.past_boxes.to(torch::kFloat64);  // [B, tau, 4]
  if (x.size(1) < 3) throw InputError("", "ConstAccel needs at least 3 past frames");
  const auto vel = x.diff(1, 1);                         // [B, tau-1, 4]
  const auto v = vel.mean(1, true);                      // [B, 1, 4]
  const auto a = vel.diff(1, 1).mean(1, true);           // [B, 1, 4]
  const auto last = x.select(1, -1).unsqueeze(1);        // X_{t0}
  const auto i = torch::arange(1, future + 1, torch::kFloat64).view({1, future, 1});
  return (last + v * i + 0.5 * a * i * i).to(torch::kFloat32);
}

namespace {

// The paper's two baselines: nothing to train or load.
class PaperBaselines : public ModelFamily {
 public:
  std::string kind() const override { return "baseline"; }
  std::string name() const override { return "the paper's baselines"; }
  ModelRole role() const override { return ModelRole::Baseline; }
  int order() const override { return 10; }
  const std::vector<Member>& members() const override {
    static const std::vector<Member> m = {{"linear", "Linear"}, {"constaccel", "ConstAccel"}};
    return m;
  }
  std::shared_ptr<Predictor> make_baseline(std::size_t member) const override {
    if (member == 0) return std::make_shared<LinearBaseline>();
    return std::make_shared<ConstAccelBaseline>();
  }
};

const RegisterModelFamily<PaperBaselines> baselines_registered;

}  // namespace

}  // namespace fvl

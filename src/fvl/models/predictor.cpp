#include "fvl/models/predictor.hpp"

#include <stdexcept>

#include <ATen/CPUGeneratorImpl.h>
#include <torch/torch.h>

namespace fvl {

torch::Generator make_generator(std::uint64_t seed) { return at::make_generator<at::CPUGeneratorImpl>(seed); }

torch::Tensor repeat_futures(const torch::Tensor& t, int k) {
  if (k < 1) throw std::invalid_argument("the number of futures K must be at least 1");
  std::vector<std::int64_t> shape{k};
  for (auto d : t.sizes()) shape.push_back(d);
  return t.unsqueeze(0).expand(shape);
}

torch::Tensor StreamingModel::decode_samples(const torch::Tensor& H, const torch::Tensor& e, int k, torch::Generator&) {
  return repeat_futures(decode(H, e), k);
}

torch::Tensor Predictor::predict_samples(const WindowBatch& batch, int future, int k, torch::Generator&) {
  return repeat_futures(predict(batch, future), k);
}

}  // namespace fvl

#include "fvl/models/loss.hpp"

#include <torch/torch.h>

#include "fvl/core/error.hpp"

namespace fvl {

Loss parse_loss(const std::string& s, const std::string& where) {
  if (s == "rmse") return Loss::Rmse;
  if (s == "euclidean") return Loss::Euclidean;
  throw InputError(where, "unknown loss '" + s + "' (expected rmse or euclidean)");
}

std::string to_string(Loss l) { return l == Loss::Euclidean ? "euclidean" : "rmse"; }

WindowLoss offset_loss(Loss loss, const torch::Tensor& predicted, const torch::Tensor& target) {
  const torch::Tensor squared = (predicted - target).square();
  WindowLoss l;
  l.offsets = predicted;
  if (loss == Loss::Rmse) {
    l.per_window = squared.flatten(1).mean(1);
    l.root = true;
  } else {
    // The epsilon keeps the norm's gradient finite at a zero error.
    l.per_window = (squared.sum(-1) + 1e-12).sqrt().mean(1);
  }
  return l;
}

torch::Tensor objective_of_mean(const torch::Tensor& mean, bool root) { return root ? mean.sqrt() : mean; }

torch::Tensor objective(const WindowLoss& l) { return objective_of_mean(l.per_window.mean(), l.root); }

}  // namespace fvl

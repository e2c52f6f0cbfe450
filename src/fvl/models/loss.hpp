#pragma once
// The training losses, defined once: the single-process trainer and the data-parallel step both
// take a model's WindowLoss (FutureModel::training_loss) and reduce it with objective(), the
// ranks adding their per-window sums first (train/trainer.cpp).
//
// The paper names no loss. Targets are the normalised offsets Y_i = (Y_{t0+i} - X_t0) / (W, H, W, H):
//   euclidean (default)  mean over windows and steps i of ||Yhat_i - Y_i||_2, the norm of the 4-d
//                        error: the authors' later code (the FOL module of their IROS 2019
//                        follow-up, MoonBlvd/tad-IROS2019, rmse_loss_fol; their sum over the
//                        steps is a constant factor, which Adam does not see);
//   rmse                 sqrt(mean((Yhat - Y)^2)) over windows, steps and coordinates, fvl's
//                        earlier choice (runs without a "loss" entry used it).
// The Euclidean loss did better on held-out validation videos (docs/METHODS.md, "Training choices":
// All FDE 16.05 +- 0.47 against 18.25 +- 2.24 px for RNN-ED-X over two seeds), so it is the
// default.

#include <string>

#include <torch/types.h>

namespace fvl {

enum class Loss { Rmse, Euclidean };
/// "rmse", "euclidean"; an InputError naming `where` for another.
Loss parse_loss(const std::string& s, const std::string& where);
std::string to_string(Loss l);

/// A mini-batch's training objective as per-window terms, so that data-parallel ranks can add
/// them: objective = the mean over all windows of per_window, or its square root when root.
/// Both losses above are of this form (every window has delta steps, so the mean over windows
/// of each window's mean is the mean over all terms).
struct WindowLoss {
  torch::Tensor per_window;  ///< [B], connected to the parameters
  bool root = false;         ///< objective = sqrt(mean): the RMSE loss
  torch::Tensor offsets;     ///< [B, delta, 4] the predicted normalised offsets (the epoch's RMSE is measured on them)
};

/// The losses of predicted normalised offsets against the targets, both [B, delta, 4].
WindowLoss offset_loss(Loss loss, const torch::Tensor& predicted, const torch::Tensor& target);
/// finish(mean): what one process backpropagates.
torch::Tensor objective(const WindowLoss& l);
/// The objective from a mean over windows (a tensor, so its derivative comes from autograd).
torch::Tensor objective_of_mean(const torch::Tensor& mean, bool root);

}  // namespace fvl

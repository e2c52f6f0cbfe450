#pragma once
// The two non-learned baselines of the paper (Experiments, "Baselines"), fitted per window and per
// box coordinate c in {cx, cy, w, h} over the tau observed frames at times s = -(tau-1) .. 0
// (0 = t0), then extrapolated to s = 1 .. delta.

#include "fvl/models/predictor.hpp"

namespace fvl {

/// Linear: least-squares straight line c(s) = a + b s through the tau past values, evaluated at
/// s = i. As the paper's "location and scale change are linear" and its released code (a linear
/// regression on the frame index).
class LinearBaseline : public Predictor {
 public:
  std::string name() const override { return "Linear"; }
  torch::Tensor predict(const WindowBatch& batch, int future) override;
};

/// ConstAccel: constant second derivative of each coordinate in the image. Velocity v and
/// acceleration a at t0 come from a least-squares quadratic c(s) = c0 + v s + a s^2 / 2 through
/// the tau past values; the prediction starts from the last observation:
///   Y_{t0+i} = X_{t0} + v i + a i^2 / 2.
/// Why least squares: it is the minimum-variance unbiased estimate of v and a under independent
/// box noise, where finite differences of the last frames amplify detector jitter; and
/// anchoring at X_{t0} keeps the prediction continuous with what was last seen, as the learned
/// models' offsets Y - X_{t0} are.
class ConstAccelBaseline : public Predictor {
 public:
  std::string name() const override { return "ConstAccel"; }
  torch::Tensor predict(const WindowBatch& batch, int future) override;
};

}  // namespace fvl

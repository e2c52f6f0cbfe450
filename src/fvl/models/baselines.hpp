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
  int min_past() const override { return 2; }  // a line needs two points
  torch::Tensor predict(const WindowBatch& batch, int future) override;
};

/// ConstAccel: constant second derivative of each coordinate in the image, extrapolated from the
/// last observation:
///   Y_{t0+i} = X_{t0} + v i + a i^2 / 2,   i = 1..delta,
/// with v the mean of the tau-1 first differences of the past values (the average velocity over
/// the observed second) and a the mean of the tau-2 second differences, both per frame.
/// v is the velocity of the window's middle, so under an exactly constant acceleration the
/// prediction trails by a (tau-1)/2 i. This is the estimator of the authors' released code, kept
/// because (1) the paper's easy/challenging split is defined by this baseline's FDE, and (2) on real
/// boxes it is the most accurate of the variants measured (KITTI validation, Car/Van/Truck,
/// tau = delta = 10, FDE / ADE px: this 29.4 / 14.0; v taken at t0 instead 31.9 / 13.9; a
/// least-squares quadratic 34.6 / 15.2, whose acceleration amplifies box jitter).
/// Starting from X_{t0} keeps the prediction continuous with what was last seen, as the learned
/// models' offsets Y - X_{t0} are.
class ConstAccelBaseline : public Predictor {
 public:
  std::string name() const override { return "ConstAccel"; }
  int min_past() const override { return 3; }  // a second difference needs three points
  torch::Tensor predict(const WindowBatch& batch, int future) override;
};

}  // namespace fvl

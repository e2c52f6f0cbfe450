#pragma once
// CV-Scale, a baseline beside the paper's two: the box centre moves at constant velocity in the
// image and the box size changes at a constant rate (constant velocity of log w and log h), both
// taken over the observed second and continued from the last observation:
//
//   c_{t0+i} = c_{t0} + i (c_{t0} - c_{t0-tau+1}) / (tau - 1)            c in {cx, cy}
//   s_{t0+i} = s_{t0} (s_{t0} / s_{t0-tau+1})^(i / (tau - 1))            s in {w, h}
//
// A car approaching at constant speed grows by a constant factor per frame to first order, which
// a straight line in pixels (Linear, ConstAccel) turns into a linear growth; a shrinking box never
// reaches zero or a negative size here. Nothing to train or load: `--models cvscale`.

#include "fvl/models/predictor.hpp"

namespace fvl {

class ConstVelocityScaleBaseline : public Predictor {
 public:
  std::string name() const override { return "CV-Scale"; }
  int min_past() const override { return 2; }  // a velocity needs two frames
  /// An InputError for a past box of zero, negative or non-finite size (no log scale).
  torch::Tensor predict(const WindowBatch& batch, int future) override;
};

}  // namespace fvl

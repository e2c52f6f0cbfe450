#pragma once
// The interface every row of the paper's Table II implements: given a batch of windows, predict
// the future boxes. Baselines and learned models alike, so evaluation treats them the same way.

#include <memory>
#include <string>

#include <torch/types.h>

#include "fvl/data/window.hpp"

namespace fvl {

class RnnEd;

/// A predictor says what it needs (the inputs it reads, the past it takes, whether it can run one
/// step per frame), so that callers such as the online predictor ask it rather than its type.
class Predictor {
 public:
  virtual ~Predictor() = default;
  /// The row name in tables: "Linear", "ConstAccel", "Conv1D", "RNN-ED-XOE", ...
  virtual std::string name() const = 0;
  /// Whether predict() reads the flow feature O / the car's ego-motion (the planned E or the past
  /// ego-motion) of the batch.
  virtual bool uses_flow() const { return false; }
  virtual bool uses_ego() const { return false; }
  /// Of uses_ego(): whether it reads the planned future ego-motion E (RNN-ED-XE/XOE), not only the
  /// past one (Conv1D).
  virtual bool uses_planned_ego() const { return uses_ego(); }
  /// The tau and delta it was trained on and only takes; 0: any (callers choose, 10 by default).
  virtual int trained_past() const { return 0; }
  virtual int trained_future() const { return 0; }
  /// The fewest past frames it predicts from (Linear 2, ConstAccel 3); 0: whole windows of tau
  /// frames only (Conv1D, any Predictor that does not say).
  virtual int min_past() const { return 0; }
  /// The RNN-ED behind it, for callers that advance its encoders one step per frame (the online
  /// predictor's streaming and staggered window modes); null when it only predicts whole windows.
  virtual std::shared_ptr<RnnEd> streaming_model() const { return nullptr; }
  /// Predicted future boxes Y_{t0+1..t0+delta}: [B, delta, 4] cx, cy, w, h in pixels. Reads the
  /// batch's past (and, per uses_*, O and E), never its future_boxes. `future` = delta.
  virtual torch::Tensor predict(const WindowBatch& batch, int future) = 0;
};

}  // namespace fvl

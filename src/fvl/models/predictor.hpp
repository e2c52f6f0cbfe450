#pragma once
// The interface every row of the paper's Table II implements: given a batch of windows, predict
// the future boxes. Baselines and learned models alike, so evaluation treats them the same way.

#include <memory>
#include <string>

#include <torch/types.h>

#include "fvl/data/window.hpp"

namespace fvl {

class Predictor {
 public:
  virtual ~Predictor() = default;
  /// The row name in tables: "Linear", "ConstAccel", "Conv1D", "RNN-ED-XOE", ...
  virtual std::string name() const = 0;
  /// Whether predict() reads the flow feature O / the planned ego-motion E of the batch.
  virtual bool uses_flow() const { return false; }
  virtual bool uses_ego() const { return false; }
  /// Predicted future boxes Y_{t0+1..t0+delta}: [B, delta, 4] cx, cy, w, h in pixels. Reads the
  /// batch's past (and, per uses_*, O and E), never its future_boxes. `future` = delta.
  virtual torch::Tensor predict(const WindowBatch& batch, int future) = 0;
};

}  // namespace fvl

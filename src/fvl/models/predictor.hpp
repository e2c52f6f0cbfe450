#pragma once
// The interface every row of the paper's Table II implements: given a batch of windows, predict
// the future boxes. Baselines and learned models alike, so evaluation treats them the same way.

#include <cstdint>
#include <memory>
#include <string>

#include <torch/types.h>

#include "fvl/data/window.hpp"
#include "fvl/kernels/precision.hpp"

namespace fvl {

/// The streaming step a model family provides when its encoders can advance one frame at a time
/// from kept states (RNN-ED): the online predictor's Streaming and staggered Window modes call it,
/// batched over the N live tracks, on normalised inputs (models/inputs.hpp). After tau steps from
/// zero states it equals the model's forward() on the window.
class StreamingModel {
 public:
  enum class Stream { X, O };
  virtual ~StreamingModel() = default;
  /// The size of one stream's state (the GRU hidden size).
  virtual int state_size() const = 0;
  /// Whether the X stream's input is the box and its change since the frame before, [N, 8]
  /// (model_inputs::box_features_step), rather than the box alone, [N, 4].
  virtual bool reads_box_velocity() const { return false; }
  /// h_t = step(h_{t-1}, input): h [N, state_size()] (zeros for a new track), input [N, 4] or
  /// [N, 8] (X: reads_box_velocity()) or [N, 50] (O; only when the model reads O).
  virtual torch::Tensor encode_step(Stream stream, const torch::Tensor& h, const torch::Tensor& input) = 0;
  /// The decoder's start from the streams' states (h_o undefined without O).
  virtual torch::Tensor fuse(const torch::Tensor& h_x, const torch::Tensor& h_o) = 0;
  /// Normalised offsets [N, delta, 4] from fuse()'s result and the planned ego-motion e
  /// [N, delta, 3] (undefined when the model does not read E).
  virtual torch::Tensor decode(const torch::Tensor& H, const torch::Tensor& e) = 0;
  /// K futures [K, N, delta, 4] from the same H and e, drawn with `generator`; a deterministic
  /// model's are K copies of decode().
  virtual torch::Tensor decode_samples(const torch::Tensor& H, const torch::Tensor& e, int k, torch::Generator& generator);
};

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
  /// Its streaming step, for callers that advance its encoders one step per frame (the online
  /// predictor's streaming and staggered window modes); null when it only predicts whole windows.
  virtual std::shared_ptr<StreamingModel> streaming_model() const { return nullptr; }
  /// The precision of its matrix products from now on (a learned model's, FutureModel::
  /// set_precision); the baselines have none.
  virtual void set_precision(kernels::Precision) {}
  /// Predicted future boxes Y_{t0+1..t0+delta}: [B, delta, 4] cx, cy, w, h in pixels. Reads the
  /// batch's past (and, per uses_*, O and E), never its future_boxes. `future` = delta.
  virtual torch::Tensor predict(const WindowBatch& batch, int future) = 0;
  /// Whether predict_samples() draws different futures (a sampling model); false: its K futures
  /// are K copies of predict(), so best-of-K is best-of-1.
  virtual bool stochastic() const { return false; }
  /// K futures [K, B, delta, 4] in pixels, drawn with `generator`: the same generator state gives
  /// the same futures. Default: predict() repeated.
  virtual torch::Tensor predict_samples(const WindowBatch& batch, int future, int k, torch::Generator& generator);
};

/// A CPU generator for predict_samples() with its seed set.
torch::Generator make_generator(std::uint64_t seed);
/// `t` [B, ...] as K copies [K, B, ...] (a view: no copy is made); K >= 1.
torch::Tensor repeat_futures(const torch::Tensor& t, int k);

}  // namespace fvl

#pragma once
// Where the future ego-motion E that RNN-ED-XE/XOE read comes from (`--ego` of fvl train, eval,
// predict and the online predictor):
//   planned    the car's plan: on recorded data what the car then did (the recorded poses after
//              t0, as the paper does); an oracle for a car without a planner
//   predicted  the ego-motion predictor's E from the past poses only (models/ego_model.hpp;
//              causal: poses up to t0)
//   none       zeros: E = 0 reads as "the car will stand still", so a model trained on planned E
//              predicts each vehicle's motion as seen from a stopped car (the ego-motion part of
//              the image motion missing), and a model trained with none learns to ignore E
// Only E changes: Conv1D's past ego-motion and every other input stay as they are.

#include <memory>
#include <string>

#include "fvl/core/setting.hpp"
#include "fvl/data/window.hpp"
#include "fvl/models/ego_model.hpp"
#include "fvl/models/predictor.hpp"

namespace fvl {

enum class EgoSource { Planned, Predicted, None };
/// "planned", "predicted", "none" (any case); errors name `where` and the value.
EgoSource parse_ego_source(const std::string& s, const std::string& where = setting("ego"));
std::string to_string(EgoSource s);

/// The batch with planned_ego replaced per `source`: predicted = `ego`'s prediction from
/// batch.past_ego (an InputError when the batch has no ego poses or `ego` is null), none = zeros
/// [B, delta, 3] (also for a batch without ego poses). planned: the batch itself.
WindowBatch with_ego_source(const WindowBatch& batch, EgoSource source, EgoPredictor* ego, int future);

/// A box predictor fed E from `source` instead of the batch's planned E; its name says so
/// ("RNN-ED-XOE pred-E", "RNN-ED-XOE no-E"). A predictor that reads no E is returned unwrapped by
/// with_ego_source(predictor, ...).
class EgoSourcedPredictor : public Predictor {
 public:
  EgoSourcedPredictor(std::shared_ptr<Predictor> inner, EgoSource source, std::shared_ptr<EgoPredictor> ego);
  std::string name() const override;
  bool uses_flow() const override { return inner_->uses_flow(); }
  /// Reads the batch's ego poses (past_ego) for predicted; none reads nothing of the car.
  bool uses_ego() const override { return source_ == EgoSource::Predicted; }
  /// What the inner model reads (this wrapper then feeds it the E of its source).
  bool uses_planned_ego() const override { return inner_->uses_planned_ego(); }
  torch::Tensor predict(const WindowBatch& batch, int future) override;
  bool stochastic() const override { return inner_->stochastic(); }
  torch::Tensor predict_samples(const WindowBatch& batch, int future, int k, torch::Generator& generator) override;
  const std::shared_ptr<Predictor>& inner() const { return inner_; }
  EgoSource source() const { return source_; }

 private:
  std::shared_ptr<Predictor> inner_;
  EgoSource source_;
  std::shared_ptr<EgoPredictor> ego_;
};

/// `predictor` fed E from `source` (planned, or a predictor that reads no E: itself).
std::shared_ptr<Predictor> with_ego_source(std::shared_ptr<Predictor> predictor, EgoSource source,
                                           std::shared_ptr<EgoPredictor> ego);

/// " pred-E", " no-E" or "": what a row name gets for its source.
std::string ego_source_suffix(EgoSource source);

}  // namespace fvl

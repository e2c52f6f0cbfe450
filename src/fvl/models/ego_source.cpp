#include "fvl/models/ego_source.hpp"

#include <algorithm>
#include <cctype>

#include <fmt/format.h>
#include <torch/torch.h>

#include "fvl/core/error.hpp"
#include "fvl/core/setting.hpp"
#include "fvl/core/text.hpp"
#include "fvl/models/model.hpp"

namespace fvl {

EgoSource parse_ego_source(const std::string& s, const std::string& where) {
  const std::string l = lowercase(s);
  if (l == "planned") return EgoSource::Planned;
  if (l == "predicted") return EgoSource::Predicted;
  if (l == "none") return EgoSource::None;
  throw InputError(where, fmt::format("unknown ego-motion source '{}'; expected planned, predicted or none", s));
}

std::string to_string(EgoSource s) {
  switch (s) {
    case EgoSource::Planned: return "planned";
    case EgoSource::Predicted: return "predicted";
    case EgoSource::None: return "none";
  }
  return "?";
}

std::string ego_source_suffix(EgoSource source) {
  switch (source) {
    case EgoSource::Planned: return "";
    case EgoSource::Predicted: return " pred-E";
    case EgoSource::None: return " no-E";
  }
  return "";
}

WindowBatch with_ego_source(const WindowBatch& batch, EgoSource source, EgoPredictor* ego, int future) {
  if (source == EgoSource::Planned) return batch;
  WindowBatch b = batch;
  if (source == EgoSource::None) {
    b.planned_ego = torch::zeros({batch.size(), future, 3});
    return b;
  }
  if (!ego) throw InputError(setting("ego", "predicted"), "no ego-motion predictor given (`ego_model=FILE`)");
  if (!batch.past_ego.defined())
    throw InputError(setting("ego", "predicted"), "the data has no ego poses: the ego-motion predictor reads the car's "
                                                   "past poses (use `ego=none`, or data with ego poses)");
  if (ego->past() > 0 && ego->past() != batch.past_ego.size(1))
    throw InputError(ego->name(), fmt::format("the ego-motion predictor was trained on {} past frames, the windows "
                                              "have {}",
                                              ego->past(), batch.past_ego.size(1)));
  torch::NoGradGuard no_grad;
  b.planned_ego = ego->predict(batch.past_ego, future).to(torch::kFloat).contiguous();
  return b;
}

EgoSourcedPredictor::EgoSourcedPredictor(std::shared_ptr<Predictor> inner, EgoSource source,
                                         std::shared_ptr<EgoPredictor> ego)
    : inner_(std::move(inner)), source_(source), ego_(std::move(ego)) {
  if (!inner_) throw std::invalid_argument("EgoSourcedPredictor: null predictor");
  if (source_ == EgoSource::Predicted && !ego_)
    throw InputError(setting("ego", "predicted"), "no ego-motion predictor given (`ego_model=FILE`)");
}

std::string EgoSourcedPredictor::name() const { return inner_->name() + ego_source_suffix(source_); }

torch::Tensor EgoSourcedPredictor::predict(const WindowBatch& batch, int future) {
  return inner_->predict(with_ego_source(batch, source_, ego_.get(), future), future);
}

torch::Tensor EgoSourcedPredictor::predict_samples(const WindowBatch& batch, int future, int k,
                                                   torch::Generator& generator) {
  return inner_->predict_samples(with_ego_source(batch, source_, ego_.get(), future), future, k, generator);
}

std::shared_ptr<Predictor> with_ego_source(std::shared_ptr<Predictor> predictor, EgoSource source,
                                           std::shared_ptr<EgoPredictor> ego) {
  if (source == EgoSource::Planned || !predictor->uses_planned_ego()) return predictor;
  return std::make_shared<EgoSourcedPredictor>(std::move(predictor), source, std::move(ego));
}

}  // namespace fvl

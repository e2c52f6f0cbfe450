#include "fvl/models/model.hpp"

#include <algorithm>
#include <cctype>
#include <stdexcept>

#include <fmt/format.h>

#include "fvl/core/error.hpp"
#include "fvl/core/text.hpp"
#include "fvl/models/conv1d.hpp"
#include "fvl/models/inputs.hpp"
#include "fvl/models/rnn_ed.hpp"

namespace fvl {

namespace {

std::string upper(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::toupper(c); });
  return s;
}

void check_sizes(int hidden, int past, int future, const std::string& where) {
  if (hidden < 1) throw InputError(where, fmt::format("hidden size must be positive, got {}", hidden));
  if (past < 1) throw InputError(where, fmt::format("past frames must be positive, got {}", past));
  if (future < 1) throw InputError(where, fmt::format("future frames must be positive, got {}", future));
}

}  // namespace

bool uses_flow(Variant v) { return v == Variant::XO || v == Variant::XOE; }
bool uses_ego(Variant v) { return v == Variant::XE || v == Variant::XOE; }

namespace {
Variant parse_variant_at(const std::string& s, const std::string& where) {
  const auto l = lowercase(s);
  if (l == "x") return Variant::X;
  if (l == "xe") return Variant::XE;
  if (l == "xo") return Variant::XO;
  if (l == "xoe") return Variant::XOE;
  throw InputError(where, fmt::format("unknown RNN-ED variant '{}'; expected x, xe, xo or xoe", s));
}
}  // namespace

Variant parse_variant(const std::string& s) { return parse_variant_at(s, "variant"); }

std::string to_string(ModelKind k) {
  switch (k) {
    case ModelKind::RnnEd: return "rnn_ed";
    case ModelKind::Conv1D: return "conv1d";
  }
  return "?";
}

ModelKind parse_model_kind(const std::string& s, const std::string& where) {
  for (ModelKind k : {ModelKind::RnnEd, ModelKind::Conv1D})
    if (s == to_string(k)) return k;
  throw InputError(where, fmt::format("unknown model kind '{}'; expected rnn_ed or conv1d", s));
}

bool ModelConfig::reads_flow() const { return kind == ModelKind::Conv1D || uses_flow(variant); }
bool ModelConfig::reads_planned_ego() const { return kind == ModelKind::RnnEd && uses_ego(variant); }
bool ModelConfig::reads_past_ego() const { return kind == ModelKind::Conv1D; }

std::string to_string(Variant v) {
  switch (v) {
    case Variant::X: return "x";
    case Variant::XE: return "xe";
    case Variant::XO: return "xo";
    case Variant::XOE: return "xoe";
  }
  return "?";
}

RnnEdArch parse_rnn_ed_arch(const std::string& s, const std::string& where) {
  const auto l = lowercase(s);
  if (l == "fvl") return RnnEdArch::Fvl;
  if (l == "keras") return RnnEdArch::Keras;
  throw InputError(where, fmt::format("unknown RNN-ED architecture '{}'; expected fvl or keras", s));
}

std::string to_string(RnnEdArch a) { return a == RnnEdArch::Keras ? "keras" : "fvl"; }

std::string ModelConfig::display_name() const {
  return kind == ModelKind::Conv1D ? "Conv1D" : "RNN-ED-" + upper(to_string(variant));
}

std::string ModelConfig::cli_name() const { return kind == ModelKind::Conv1D ? "conv1d" : to_string(variant); }

ModelConfig ModelConfig::from_cli_name(const std::string& name, int hidden, int past, int future) {
  ModelConfig c;
  auto l = lowercase(name);
  if (l.rfind("rnn-ed-", 0) == 0) l = l.substr(7);  // the table names work too
  if (l == "conv1d") {
    c.kind = ModelKind::Conv1D;
  } else if (l == "x" || l == "xe" || l == "xo" || l == "xoe") {
    c.kind = ModelKind::RnnEd;
    c.variant = parse_variant(l);
  } else {
    throw InputError("--model", fmt::format("unknown model '{}'; expected x, xe, xo, xoe or conv1d", name));
  }
  check_sizes(hidden, past, future, "--model " + name);
  c.hidden = hidden;
  c.past = past;
  c.future = future;
  return c;
}

nlohmann::json ModelConfig::to_json() const {
  nlohmann::json j = {{"kind", to_string(kind)}, {"hidden", hidden}, {"past", past}, {"future", future}};
  if (kind == ModelKind::RnnEd) {
    j["variant"] = to_string(variant);
    if (arch != RnnEdArch::Fvl) j["arch"] = to_string(arch);  // default-arch checkpoints stay as they were
  }
  return j;
}

ModelConfig ModelConfig::from_json(const nlohmann::json& j, const std::string& where) {
  if (!j.is_object()) throw InputError(where, "model config must be a JSON object");
  auto get_int = [&](const char* key) {
    if (!j.contains(key)) throw InputError(where + ":" + key, "missing");
    const auto& v = j.at(key);
    if (!v.is_number_integer()) throw InputError(where + ":" + key, "must be an integer, got " + v.dump());
    return v.get<int>();
  };
  ModelConfig c;
  if (!j.contains("kind") || !j.at("kind").is_string())
    throw InputError(where + ":kind", "missing or not a string (\"rnn_ed\" or \"conv1d\")");
  c.kind = parse_model_kind(j.at("kind").get<std::string>(), where + ":kind");
  if (c.kind == ModelKind::RnnEd) {
    if (!j.contains("variant") || !j.at("variant").is_string())
      throw InputError(where + ":variant", "missing or not a string (x, xe, xo or xoe)");
    c.variant = parse_variant_at(j.at("variant").get<std::string>(), where + ":variant");
    if (j.contains("arch")) {
      if (!j.at("arch").is_string()) throw InputError(where + ":arch", "must be a string (fvl or keras)");
      c.arch = parse_rnn_ed_arch(j.at("arch").get<std::string>(), where + ":arch");
    }
  }
  c.hidden = get_int("hidden");
  c.past = get_int("past");
  c.future = get_int("future");
  check_sizes(c.hidden, c.past, c.future, where);
  return c;
}

std::shared_ptr<FutureModel> make_model(const ModelConfig& config) {
  check_sizes(config.hidden, config.past, config.future, config.display_name());
  switch (config.kind) {
    case ModelKind::RnnEd: return std::make_shared<RnnEd>(config);
    case ModelKind::Conv1D: return std::make_shared<Conv1D>(config);
  }
  throw std::logic_error("make_model: a ModelKind without a model");
}

torch::Tensor target_offsets(const WindowBatch& batch) {
  if (!batch.future_boxes.defined() || !batch.past_boxes.defined() || !batch.image_size.defined())
    throw InputError("batch", "the training target needs past_boxes, future_boxes and image_size");
  auto last = batch.past_boxes.select(1, -1).unsqueeze(1);
  return (batch.future_boxes - last) / model_inputs::box_scale(batch.image_size);
}

torch::Tensor offsets_to_boxes(const torch::Tensor& offsets, const WindowBatch& batch) {
  auto last = batch.past_boxes.select(1, -1).unsqueeze(1);
  return offsets * model_inputs::box_scale(batch.image_size) + last;
}

LearnedPredictor::LearnedPredictor(std::shared_ptr<FutureModel> model) : model_(std::move(model)) {
  if (!model_) throw std::invalid_argument("LearnedPredictor: null model");
  model_->eval();  // batch normalisation (Conv1D) uses its running statistics from here on
}

std::string LearnedPredictor::name() const { return model_->config().display_name(); }

bool LearnedPredictor::uses_flow() const { return model_->config().reads_flow(); }

bool LearnedPredictor::uses_ego() const {
  const auto& c = model_->config();
  return c.reads_planned_ego() || c.reads_past_ego();
}

bool LearnedPredictor::uses_planned_ego() const { return model_->config().reads_planned_ego(); }

int LearnedPredictor::min_past() const {
  const auto& c = model_->config();
  if (c.kind != ModelKind::RnnEd) return 0;  // Conv1D's convolutions take tau frames
  // The encoders run over any number of frames; but O of a video's first frame comes from the
  // pair (1, 2) (data/track.hpp), so a model reading O at a track's first frame would see frame 2.
  return std::min(c.past, c.reads_flow() ? 2 : 1);
}

std::shared_ptr<RnnEd> LearnedPredictor::streaming_model() const { return std::dynamic_pointer_cast<RnnEd>(model_); }

torch::Tensor LearnedPredictor::predict(const WindowBatch& batch, int future) {
  const auto& c = model_->config();
  if (future != c.future)
    throw InputError(c.display_name(), fmt::format("the model predicts {} future frames, asked for {}",
                                                   c.future, future));
  // NoGradGuard rather than InferenceMode: callers may modify the result in place.
  torch::NoGradGuard no_grad;
  return offsets_to_boxes(model_->forward(batch), batch);
}

}  // namespace fvl

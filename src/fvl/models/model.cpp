#include "fvl/models/model.hpp"

#include <algorithm>
#include <stdexcept>

#include <fmt/format.h>

#include "fvl/core/error.hpp"
#include "fvl/core/setting.hpp"
#include "fvl/core/text.hpp"
#include "fvl/models/inputs.hpp"
#include "fvl/models/registry.hpp"

namespace fvl {

namespace {

void check_sizes(int hidden, int past, int future, const std::string& where) {
  if (hidden < 1) throw InputError(where, fmt::format("hidden size must be positive, got {}", hidden));
  if (past < 1) throw InputError(where, fmt::format("past frames must be positive, got {}", past));
  if (future < 1) throw InputError(where, fmt::format("future frames must be positive, got {}", future));
}

// "rnn_ed or conv1d": the kinds of the learned box families.
std::string learned_kinds() {
  std::vector<std::string> kinds;
  for (const ModelFamily* f : model_families())
    if (f->role() == ModelRole::Learned) kinds.push_back(f->kind());
  return join_or(kinds);
}

const ModelFamily* learned_family(const std::string& kind) {
  const ModelFamily* f = find_model_family(kind);
  return f && f->role() == ModelRole::Learned ? f : nullptr;
}

}  // namespace

bool uses_flow(Variant v) { return v == Variant::XO || v == Variant::XOE; }
bool uses_ego(Variant v) { return v == Variant::XE || v == Variant::XOE; }

namespace {

// The names of an enum's values, in their order.
template <class E>
using Names = std::initializer_list<std::pair<const char*, E>>;

template <class E>
E parse_name(const std::string& s, const std::string& where, const char* what, Names<E> names) {
  const auto l = lowercase(s);
  std::vector<std::string> all;
  for (const auto& [name, value] : names) {
    if (l == name) return value;
    all.push_back(name);
  }
  throw InputError(where, fmt::format("unknown {} '{}'; expected {}", what, s, join_or(all)));
}

template <class E>
std::string name_of(E e, Names<E> names) {
  for (const auto& [name, value] : names)
    if (value == e) return name;
  return "?";
}

const Names<Variant> kVariantNames = {{"x", Variant::X}, {"xe", Variant::XE}, {"xo", Variant::XO}, {"xoe", Variant::XOE}};
const Names<RnnEdArch> kArchNames = {{"fvl", RnnEdArch::Fvl}, {"keras", RnnEdArch::Keras}};
const Names<BoxInput> kBoxInputNames = {{"position", BoxInput::Position}, {"position+velocity", BoxInput::PositionVelocity}};

}  // namespace

Variant parse_variant(const std::string& s, const std::string& where) {
  return parse_name(s, where, "RNN-ED variant", kVariantNames);
}
std::string to_string(Variant v) { return name_of(v, kVariantNames); }

RnnEdArch parse_rnn_ed_arch(const std::string& s, const std::string& where) {
  return parse_name(s, where, "RNN-ED architecture", kArchNames);
}
std::string to_string(RnnEdArch a) { return name_of(a, kArchNames); }

BoxInput parse_box_input(const std::string& s, const std::string& where) {
  return parse_name(s, where, "box input", kBoxInputNames);
}
std::string to_string(BoxInput b) { return name_of(b, kBoxInputNames); }

const ModelFamily& ModelConfig::family() const {
  if (const ModelFamily* f = learned_family(kind)) return *f;
  throw std::logic_error("ModelConfig: no learned model family of kind '" + kind + "'");
}

bool ModelConfig::reads_flow() const { return family().inputs(*this).flow; }
bool ModelConfig::reads_planned_ego() const { return family().inputs(*this).planned_ego; }
bool ModelConfig::reads_past_ego() const { return family().inputs(*this).past_ego; }

std::string ModelConfig::display_name() const { return family().members().at(family().member_of(*this)).display; }
std::string ModelConfig::cli_name() const { return family().members().at(family().member_of(*this)).cli; }

ModelConfig ModelConfig::defaults(const std::string& name) {
  const auto m = find_model(name);
  if (!m || m->family->role() != ModelRole::Learned)
    throw InputError(setting("model"), fmt::format("unknown model '{}'; expected {}", name, model_name_list({ModelRole::Learned})));
  ModelConfig c = m->family->defaults(m->member);
  c.kind = m->family->kind();
  return c;
}

ModelConfig ModelConfig::from_cli_name(const std::string& name, int hidden, int past, int future) {
  ModelConfig c = defaults(name);
  check_sizes(hidden, past, future, setting("model", name));
  c.hidden = hidden;
  c.past = past;
  c.future = future;
  return c;
}

nlohmann::json ModelConfig::to_json() const {
  nlohmann::json j = {{"kind", kind}, {"hidden", hidden}, {"past", past}, {"future", future}};
  family().write_keys(*this, j);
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
  if (!j.contains("kind") || !j.at("kind").is_string())
    throw InputError(where + ":kind", fmt::format("missing or not a string ({})", learned_kinds()));
  const std::string kind = j.at("kind").get<std::string>();
  const ModelFamily* f = learned_family(kind);
  if (!f) throw InputError(where + ":kind", fmt::format("unknown model kind '{}'; expected {}", kind, learned_kinds()));
  ModelConfig c = f->defaults(0);
  c.kind = kind;
  f->read_keys(c, j, where);
  c.hidden = get_int("hidden");
  c.past = get_int("past");
  c.future = get_int("future");
  check_sizes(c.hidden, c.past, c.future, where);
  return c;
}

std::shared_ptr<FutureModel> make_model(const ModelConfig& config) {
  check_sizes(config.hidden, config.past, config.future, config.display_name());
  return config.family().make(config);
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

WindowLoss FutureModel::training_loss(const WindowBatch& batch, const torch::Tensor& target, Loss loss) {
  return offset_loss(loss, forward(batch), target);
}

torch::Tensor FutureModel::sample(const WindowBatch& batch, int k, torch::Generator&) {
  return repeat_futures(forward(batch), k);
}

void FutureModel::set_spread(double) {
  throw std::logic_error(config().display_name() + " draws no futures: it has no spread to set");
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

int LearnedPredictor::min_past() const { return model_->config().family().min_past(model_->config()); }

// A family streams when its model implements the streaming step (RNN-ED).
std::shared_ptr<StreamingModel> LearnedPredictor::streaming_model() const {
  return std::dynamic_pointer_cast<StreamingModel>(model_);
}

namespace {
void check_future(const ModelConfig& c, int future) {
  if (future != c.future)
    throw InputError(c.display_name(), fmt::format("the model predicts {} future frames, asked for {}",
                                                   c.future, future));
}
}  // namespace

torch::Tensor LearnedPredictor::predict(const WindowBatch& batch, int future) {
  check_future(model_->config(), future);
  // NoGradGuard rather than InferenceMode: callers may modify the result in place.
  torch::NoGradGuard no_grad;
  return offsets_to_boxes(model_->forward(batch), batch);
}

torch::Tensor LearnedPredictor::predict_samples(const WindowBatch& batch, int future, int k, torch::Generator& generator) {
  if (!stochastic()) return Predictor::predict_samples(batch, future, k, generator);
  check_future(model_->config(), future);
  torch::NoGradGuard no_grad;
  return offsets_to_boxes(model_->sample(batch, k, generator), batch);
}

}  // namespace fvl

#include "fvl/models/ego_model.hpp"

#include <cmath>

#include <fmt/format.h>

#include "fvl/core/error.hpp"
#include "fvl/models/inputs.hpp"
#include "fvl/models/registry.hpp"

namespace fvl {

namespace {

void check_sizes(int hidden, int past, int future, const std::string& where) {
  if (hidden < 1) throw InputError(where, fmt::format("hidden size must be positive, got {}", hidden));
  if (past < 2) throw InputError(where, fmt::format("the ego-motion predictor needs at least 2 past frames, got {}", past));
  if (future < 1) throw InputError(where, fmt::format("future frames must be positive, got {}", future));
}

void check_past(const torch::Tensor& past_ego, const std::string& name) {
  if (!past_ego.defined())
    throw InputError(name, "no past ego-motion (the car's poses up to t0); this needs data with ego poses");
  if (past_ego.dim() != 3 || past_ego.size(1) < 1 || past_ego.size(2) != 3)
    throw InputError(name, fmt::format("past ego-motion has {} dimensions, expected [B, T, 3] with T >= 1",
                                       past_ego.dim()));
}

torch::Tensor denormalise_ego(const torch::Tensor& e) {
  const auto m = static_cast<float>(model_inputs::kEgoMetres);
  return e * torch::tensor({1.0f, m, m});
}

}  // namespace

std::string EgoConfig::describe() const {
  std::string s = fmt::format("{} hidden {}", kDisplayName, hidden);
  if (horizon() != Horizon{}) s += ' ' + text();
  return s;
}

nlohmann::json EgoConfig::to_json() const {
  return {{"kind", kKind}, {"hidden", hidden}, {"past", past}, {"future", future}};
}

EgoConfig EgoConfig::from_json(const nlohmann::json& j, const std::string& where) {
  if (!j.is_object()) throw InputError(where, "model config must be a JSON object");
  if (j.value("kind", "") != kKind)
    throw InputError(where + ":kind", fmt::format("expected an ego-motion predictor (kind \"ego\"), got {}",
                                                  j.contains("kind") ? j.at("kind").dump() : "none"));
  auto get_int = [&](const char* key) {
    if (!j.contains(key) || !j.at(key).is_number_integer())
      throw InputError(where + ":" + key, "missing or not an integer");
    return j.at(key).get<int>();
  };
  EgoConfig c;
  c.hidden = get_int("hidden");
  c.past = get_int("past");
  c.future = get_int("future");
  check_sizes(c.hidden, c.past, c.future, where);
  return c;
}

torch::Tensor constant_velocity_ego(const torch::Tensor& past_ego, int future) {
  check_past(past_ego, "constant velocity");
  const auto p = past_ego.to(torch::kFloat64);
  const int64_t B = p.size(0), T = p.size(1);
  if (T < 2) return torch::zeros({B, future, 3}, past_ego.options());
  // Per-frame motions t-1 -> t in the vehicle frame at t-1 (relative_motion), then their mean.
  const auto prev = p.slice(1, 0, T - 1), cur = p.slice(1, 1, T);
  const auto py = prev.select(2, 0), c = torch::cos(py), s = torch::sin(py);
  const auto dx = cur.select(2, 1) - prev.select(2, 1), dz = cur.select(2, 2) - prev.select(2, 2);
  const auto dyaw = cur.select(2, 0) - py;
  const auto step_yaw = torch::atan2(torch::sin(dyaw), torch::cos(dyaw)).mean(1);  // wrapped, as relative_motion
  const auto step_x = (c * dx - s * dz).mean(1), step_z = (s * dx + c * dz).mean(1);
  // The same step repeated, composed as compose_planned_ego_motion does.
  auto yaw = torch::zeros({B}, p.options()), tx = torch::zeros({B}, p.options()), tz = torch::zeros({B}, p.options());
  std::vector<torch::Tensor> out;
  for (int i = 0; i < future; ++i) {
    const auto cy = torch::cos(yaw), sy = torch::sin(yaw);
    tx = tx + cy * step_x + sy * step_z;
    tz = tz - sy * step_x + cy * step_z;
    yaw = yaw + step_yaw;
    out.push_back(torch::stack({yaw, tx, tz}, 1));
  }
  return torch::stack(out, 1).to(past_ego.scalar_type());
}

EgoModel::EgoModel(const EgoConfig& config) : config_(config) {
  check_sizes(config.hidden, config.past, config.future, config.describe());
  const int h = config.hidden;
  phi_in = register_module("phi_in", torch::nn::Linear(6, h));
  gru_enc = register_module("gru_enc", torch::nn::GRUCell(h, h));
  phi_H = register_module("phi_H", torch::nn::Linear(h, h));
  phi_Y = register_module("phi_Y", torch::nn::Linear(h, h));
  gru_dec = register_module("gru_dec", torch::nn::GRUCell(h, h));
  phi_out = register_module("phi_out", torch::nn::Linear(h, 3));
  // The untrained model is the constant-velocity baseline (header comment).
  torch::NoGradGuard no_grad;
  phi_out->weight.zero_();
  phi_out->bias.zero_();
}

torch::Tensor EgoModel::forward_normalised(const torch::Tensor& past_ego) {
  check_past(past_ego, config_.describe());
  const auto p = model_inputs::normalise_ego(past_ego);
  const int64_t B = p.size(0), T = p.size(1);
  auto d = torch::zeros_like(p);
  if (T > 1) d.slice(1, 1, T).copy_(p.slice(1, 1, T) - p.slice(1, 0, T - 1));
  const auto u = torch::relu(phi_in(torch::cat({p, d * 10.0}, 2)));  // [B, T, H]
  auto h = torch::zeros({B, config_.hidden}, p.options());
  for (int64_t t = 0; t < T; ++t) h = gru_enc(u.select(1, t), h);
  h = torch::relu(phi_H(h));
  std::vector<torch::Tensor> out;
  for (int i = 0; i < config_.future; ++i) {
    h = gru_dec(torch::relu(phi_Y(h)), h);
    out.push_back(phi_out(h));
  }
  const auto cv = model_inputs::normalise_ego(constant_velocity_ego(past_ego, config_.future));
  return cv + torch::stack(out, 1);
}

torch::Tensor EgoModel::forward(const torch::Tensor& past_ego) { return denormalise_ego(forward_normalised(past_ego)); }

torch::Tensor ConstantVelocityEgo::predict(const torch::Tensor& past_ego, int future) {
  return constant_velocity_ego(past_ego, future);
}

torch::Tensor ZeroEgo::predict(const torch::Tensor& past_ego, int future) {
  check_past(past_ego, "zero motion");
  return torch::zeros({past_ego.size(0), future, 3}, past_ego.options());
}

LearnedEgo::LearnedEgo(std::shared_ptr<EgoModel> model, std::string name)
    : model_(std::move(model)), name_(std::move(name)) {
  if (!model_) throw std::invalid_argument("LearnedEgo: null model");
  model_->eval();
}

torch::Tensor LearnedEgo::predict(const torch::Tensor& past_ego, int future) {
  if (future != model_->config().future)
    throw InputError(name_, fmt::format("the ego-motion predictor predicts {} future frames, asked for {}",
                                        model_->config().future, future));
  torch::NoGradGuard no_grad;
  return model_->forward(past_ego);
}

namespace {

// The future ego-motion predictor: trained by fvl train --model ego, given to --ego-model.
class EgoFamily : public ModelFamily {
 public:
  std::string kind() const override { return EgoConfig::kKind; }
  std::string name() const override { return EgoConfig::kDisplayName; }
  ModelRole role() const override { return ModelRole::EgoMotion; }
  int order() const override { return 90; }
  const std::vector<Member>& members() const override {
    static const std::vector<Member> m = {{"ego", EgoConfig::kDisplayName}};
    return m;
  }
  int default_hidden() const override { return EgoConfig{}.hidden; }
};

const RegisterModelFamily<EgoFamily> ego_model_registered;

}  // namespace

}  // namespace fvl

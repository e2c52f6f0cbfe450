#include "fvl/models/rnn_ed.hpp"

#include <algorithm>
#include <array>

#include "fvl/core/error.hpp"
#include "fvl/data/track.hpp"
#include "fvl/kernels/linear_kernels.hpp"
#include "fvl/models/inputs.hpp"

namespace fvl {

namespace F = torch::nn::functional;

RnnEd::RnnEd(const ModelConfig& config) : config_(config) {
  const int h = config.hidden;
  const bool o = uses_flow(config.variant), e = uses_ego(config.variant);
  phi_X = register_module("phi_X", torch::nn::Linear(model_inputs::box_feature_dim(config.box_input), h));
  gru_X = register_module("gru_X", torch::nn::GRUCell(h, h));
  if (o) {
    phi_O = register_module("phi_O", torch::nn::Linear(kFlowDim, h));
    gru_O = register_module("gru_O", torch::nn::GRUCell(h, h));
  }
  phi_H = register_module("phi_H", torch::nn::Linear(h, h));
  phi_Y = register_module("phi_Y", torch::nn::Linear(h, h));
  if (e) phi_e = register_module("phi_e", torch::nn::Linear(3, h));
  gru_Y = register_module("gru_Y", torch::nn::GRUCell(h, h));
  phi_out = register_module("phi_out", torch::nn::Linear(h, 4));
}

RnnEd::Inputs RnnEd::normalised_inputs(const WindowBatch& batch) const {
  const Variant v = config_.variant;
  model_inputs::check_batch(batch, {uses_flow(v), uses_ego(v), false}, config_.past, config_.future,
                            config_.display_name());
  Inputs in;
  in.x = model_inputs::box_features(model_inputs::normalise_boxes(batch.past_boxes, batch.image_size), config_.box_input);
  if (uses_flow(v)) in.o = model_inputs::normalise_flow(batch.past_flow, batch.image_size);
  if (uses_ego(v)) in.e = model_inputs::normalise_ego(batch.planned_ego);
  return in;
}

torch::Tensor RnnEd::forward_reference(const WindowBatch& batch) {
  auto in = normalised_inputs(batch);
  return decode_reference(encode_reference(in.x, in.o), in.e);
}

torch::Tensor RnnEd::forward(const WindowBatch& batch) {
  auto in = normalised_inputs(batch);
  return decode(encode(in.x, in.o), in.e);
}

gru::Cell RnnEd::cell(const torch::nn::GRUCell& g) {
  return {g->weight_ih, g->bias_ih, g->weight_hh, g->bias_hh};
}

gru::Activation RnnEd::activation() const {
  return keras() ? gru::Activation::Relu : gru::Activation::Tanh;
}

torch::Tensor RnnEd::output(const torch::Tensor& h) {
  auto y = phi_out(h);
  return keras() ? torch::tanh(y) : y;
}

torch::Tensor RnnEd::relu_of(torch::nn::Linear& phi, const torch::Tensor& x, bool fast) {
  if (!fast) return torch::relu(phi->forward(x));
  return gru::linear(x, phi->weight, phi->bias, true, cache_.get());
}

torch::Tensor RnnEd::gru_step_reference(torch::nn::GRUCell& g, const torch::Tensor& x,
                                        const torch::Tensor& h) {
  if (!keras()) return g(x, h);
  // GRUCell's gates with a ReLU candidate (the module itself has only tanh).
  auto gi = F::linear(x, g->weight_ih, g->bias_ih).chunk(3, 1);
  auto gh = F::linear(h, g->weight_hh, g->bias_hh).chunk(3, 1);
  auto r = torch::sigmoid(gi[0] + gh[0]), z = torch::sigmoid(gi[1] + gh[1]);
  auto n = torch::relu(gi[2] + r * gh[2]);
  return (1 - z) * n + z * h;
}

torch::Tensor RnnEd::encode_reference(const torch::Tensor& x, const torch::Tensor& o) {
  auto h_x = torch::zeros({x.size(0), hidden()}, x.options());
  for (int64_t t = 0; t < x.size(1); ++t) h_x = gru_step_reference(gru_X, torch::relu(phi_X(x.select(1, t))), h_x);
  torch::Tensor h_o;
  if (gru_O) {
    h_o = torch::zeros({o.size(0), hidden()}, o.options());
    for (int64_t t = 0; t < o.size(1); ++t) h_o = gru_step_reference(gru_O, torch::relu(phi_O(o.select(1, t))), h_o);
  }
  return fuse_with(h_x, h_o, false);
}

torch::Tensor RnnEd::decode_reference(const torch::Tensor& H, const torch::Tensor& e) {
  auto h = H;
  std::vector<torch::Tensor> out;
  for (int i = 0; i < config_.future; ++i) {
    auto f = keras() && i == 0 ? torch::zeros_like(h) : torch::relu(phi_Y(h));
    if (phi_e) f = (f + torch::relu(phi_e(e.select(1, i)))) * 0.5;
    h = gru_step_reference(gru_Y, f, h);
    out.push_back(output(h));
  }
  return torch::stack(out, 1);
}

torch::Tensor RnnEd::encode(const torch::Tensor& x, const torch::Tensor& o) {
  if (gru_O && !o.defined()) throw std::logic_error(config_.display_name() + ": encode needs O");
  if (!fused()) return encode_reference(x, o);
  // phi of all steps at once, then both GRU encoders in one fused call.
  std::vector<torch::Tensor> u{relu_of(phi_X, x, true)}, h0{torch::zeros({x.size(0), hidden()}, x.options())};
  std::vector<gru::Cell> cells{cell(gru_X)};
  if (gru_O) {
    u.push_back(relu_of(phi_O, o, true));
    h0.push_back(h0[0]);
    cells.push_back(cell(gru_O));
  }
  auto h = gru::encoders(u, h0, cells, cache_.get(), activation(), precision());
  return fuse(h[0], gru_O ? h[1] : torch::Tensor());
}

torch::Tensor RnnEd::encode_step(Stream stream, const torch::Tensor& h, const torch::Tensor& input) {
  if (stream == Stream::O && !gru_O) throw std::logic_error(config_.display_name() + " has no flow encoder");
  auto& phi = stream == Stream::X ? phi_X : phi_O;
  auto& gru = stream == Stream::X ? gru_X : gru_O;
  if (!fused()) return gru_step_reference(gru, torch::relu(phi(input)), h);
  return gru::encoders({relu_of(phi, input, true).unsqueeze(1)}, {h}, {cell(gru)}, cache_.get(), activation(), precision())[0];
}

torch::Tensor RnnEd::fuse(const torch::Tensor& h_x, const torch::Tensor& h_o) { return fuse_with(h_x, h_o, fused()); }

torch::Tensor RnnEd::fuse_with(const torch::Tensor& h_x, const torch::Tensor& h_o, bool fast) {
  if (gru_O && !h_o.defined()) throw std::logic_error(config_.display_name() + ": fuse needs h^O");
  auto avg = h_o.defined() ? (h_x + h_o) * 0.5 : h_x;
  return relu_of(phi_H, avg, fast);
}

torch::Tensor RnnEd::decode(const torch::Tensor& H, const torch::Tensor& e) {
  if (phi_e && !e.defined()) throw std::logic_error(config_.display_name() + ": decode needs E");
  if (!fused()) return decode_reference(H, e);
  torch::Tensor ue = phi_e ? relu_of(phi_e, e, true) : torch::Tensor();
  auto hs = gru::decoder(H, ue, phi_Y->weight, phi_Y->bias, cell(gru_Y), config_.future, cache_.get(),
                         activation(), keras(), precision());
  return output(hs);
}

ModelConfig RnnEdVariantFamily::defaults(std::size_t member) const {
  ModelConfig c;
  c.kind = kind();
  c.variant = kVariants.at(member);
  c.hidden = default_hidden();
  return c;
}

std::size_t RnnEdVariantFamily::member_of(const ModelConfig& c) const {
  return static_cast<std::size_t>(std::find(kVariants.begin(), kVariants.end(), c.variant) - kVariants.begin());
}

ModelInputs RnnEdVariantFamily::inputs(const ModelConfig& c) const { return {uses_flow(c.variant), uses_ego(c.variant), false}; }

int RnnEdVariantFamily::min_past(const ModelConfig& c) const {
  // The encoders run over any number of frames; but O of a video's first frame comes from the
  // pair (1, 2) (data/track.hpp), so a model reading O at a track's first frame would see frame 2.
  return std::min(c.past, uses_flow(c.variant) ? 2 : 1);
}

void RnnEdVariantFamily::write_keys(const ModelConfig& c, nlohmann::json& j) const {
  j["variant"] = to_string(c.variant);
  if (c.box_input != BoxInput::Position) j["box_input"] = to_string(c.box_input);  // earlier checkpoints stay as they were
}

void RnnEdVariantFamily::read_keys(ModelConfig& c, const nlohmann::json& j, const std::string& where) const {
  if (!j.contains("variant") || !j.at("variant").is_string())
    throw InputError(where + ":variant", "missing or not a string (x, xe, xo or xoe)");
  c.variant = parse_variant(j.at("variant").get<std::string>(), where + ":variant");
  if (j.contains("box_input")) {
    if (!j.at("box_input").is_string())
      throw InputError(where + ":box_input", "must be a string (position or position+velocity)");
    c.box_input = parse_box_input(j.at("box_input").get<std::string>(), where + ":box_input");
  }
}

namespace {

// RNN-ED-X, -XE, -XO, -XOE: one implementation; the variant says which streams it builds.
class RnnEdFamily : public RnnEdVariantFamily {
 public:
  std::string kind() const override { return "rnn_ed"; }
  std::string name() const override { return "RNN-ED"; }
  int order() const override { return 30; }  // after Conv1D, as in the paper's Table II
  const std::vector<Member>& members() const override {
    static const std::vector<Member> m = {{"x", "RNN-ED-X"}, {"xe", "RNN-ED-XE"}, {"xo", "RNN-ED-XO"}, {"xoe", "RNN-ED-XOE"}};
    return m;
  }
  // "variant", and "arch" unless it is the default (checkpoints of the default stay as they were).
  void write_keys(const ModelConfig& c, nlohmann::json& j) const override {
    RnnEdVariantFamily::write_keys(c, j);
    if (c.arch != RnnEdArch::Fvl) j["arch"] = to_string(c.arch);
  }
  void read_keys(ModelConfig& c, const nlohmann::json& j, const std::string& where) const override {
    RnnEdVariantFamily::read_keys(c, j, where);
    if (j.contains("arch")) {
      if (!j.at("arch").is_string()) throw InputError(where + ":arch", "must be a string (fvl or keras)");
      c.arch = parse_rnn_ed_arch(j.at("arch").get<std::string>(), where + ":arch");
    }
  }
  std::shared_ptr<FutureModel> make(const ModelConfig& c) const override { return std::make_shared<RnnEd>(c); }
  bool streams() const override { return true; }  // RnnEd is a StreamingModel
};

const RegisterModelFamily<RnnEdFamily> rnn_ed_registered;

}  // namespace

}  // namespace fvl

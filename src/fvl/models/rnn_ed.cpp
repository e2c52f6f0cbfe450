#include "fvl/models/rnn_ed.hpp"

#include "fvl/core/error.hpp"
#include "fvl/data/track.hpp"
#include "fvl/models/inputs.hpp"

namespace fvl {

namespace F = torch::nn::functional;

RnnEd::RnnEd(const ModelConfig& config) : config_(config) {
  const int h = config.hidden;
  const bool o = uses_flow(config.variant), e = uses_ego(config.variant);
  phi_X = register_module("phi_X", torch::nn::Linear(4, h));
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
  in.x = model_inputs::normalise_boxes(batch.past_boxes, batch.image_size);
  if (uses_flow(v)) in.o = model_inputs::normalise_flow(batch.past_flow, batch.image_size);
  if (uses_ego(v)) in.e = model_inputs::normalise_ego(batch.future_ego);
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

torch::Tensor RnnEd::encode_reference(const torch::Tensor& x, const torch::Tensor& o) {
  auto h_x = torch::zeros({x.size(0), hidden()});
  for (int64_t t = 0; t < x.size(1); ++t) h_x = gru_X(torch::relu(phi_X(x.select(1, t))), h_x);
  torch::Tensor h_o;
  if (o.defined()) {
    h_o = torch::zeros({o.size(0), hidden()});
    for (int64_t t = 0; t < o.size(1); ++t) h_o = gru_O(torch::relu(phi_O(o.select(1, t))), h_o);
  }
  return fuse(h_x, h_o);
}

torch::Tensor RnnEd::decode_reference(const torch::Tensor& H, const torch::Tensor& e) {
  auto h = H;
  std::vector<torch::Tensor> out;
  for (int i = 0; i < config_.future; ++i) {
    auto f = torch::relu(phi_Y(h));
    if (e.defined()) f = (f + torch::relu(phi_e(e.select(1, i)))) * 0.5;
    h = gru_Y(f, h);
    out.push_back(phi_out(h));
  }
  return torch::stack(out, 1);
}

torch::Tensor RnnEd::encode(const torch::Tensor& x, const torch::Tensor& o) {
  return encode_reference(x, o);
}

torch::Tensor RnnEd::encode_step(Stream stream, const torch::Tensor& h, const torch::Tensor& input) {
  if (stream == Stream::X) return gru_X(torch::relu(phi_X(input)), h);
  if (!gru_O) throw std::logic_error(config_.display_name() + " has no flow encoder");
  return gru_O(torch::relu(phi_O(input)), h);
}

torch::Tensor RnnEd::fuse(const torch::Tensor& h_x, const torch::Tensor& h_o) {
  if (gru_O && !h_o.defined()) throw std::logic_error(config_.display_name() + ": fuse needs h^O");
  auto avg = h_o.defined() ? (h_x + h_o) * 0.5 : h_x;
  return torch::relu(phi_H(avg));
}

torch::Tensor RnnEd::decode(const torch::Tensor& H, const torch::Tensor& e) {
  return decode_reference(H, e);
}

}  // namespace fvl

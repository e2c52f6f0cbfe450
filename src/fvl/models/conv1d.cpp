#include "fvl/models/conv1d.hpp"

#include <fmt/format.h>

#include "fvl/core/error.hpp"
#include "fvl/data/track.hpp"
#include "fvl/models/inputs.hpp"

namespace fvl {

namespace nn = torch::nn;

namespace {

void add_conv(nn::Sequential& s, int in, int out, int kernel) {
  s->push_back(nn::Conv1d(nn::Conv1dOptions(in, out, kernel)));
  s->push_back(nn::BatchNorm1d(out));
  s->push_back(nn::ReLU());
}

void add_deconv(nn::Sequential& s, int in, int out, int kernel) {
  s->push_back(nn::ConvTranspose1d(nn::ConvTranspose1dOptions(in, out, kernel)));
  s->push_back(nn::BatchNorm1d(out));
  s->push_back(nn::ReLU());
}

nn::Sequential stream_encoder(int in, int c) {
  nn::Sequential s;
  add_conv(s, in, c / 4, 3);
  add_conv(s, c / 4, c / 2, 3);
  add_conv(s, c / 2, c, 3);
  add_conv(s, c, c, 3);
  return s;
}

}  // namespace

Conv1D::Conv1D(const ModelConfig& config) : config_(config) {
  const int c = config.hidden, tau = config.past, delta = config.future;
  if (c < 4 || c % 4 != 0)
    throw InputError("Conv1D", fmt::format("the channel width (hidden) must be a positive multiple of 4, got {}", c));
  if (tau < 9 || delta < tau - 2)
    throw InputError("Conv1D", fmt::format("needs at least 9 past frames and future >= past - 2 "
                                           "(four kernel-3 convolutions), got past {} future {}",
                                           tau, delta));
  enc_X = register_module("enc_X", stream_encoder(4, c));
  enc_O = register_module("enc_O", stream_encoder(kFlowDim, c));
  enc_ego = register_module("enc_ego", stream_encoder(3, c));
  nn::Sequential d;
  add_deconv(d, 3 * c, c, delta - tau + 3);
  add_deconv(d, c, c / 2, 3);
  add_deconv(d, c / 2, c / 4, 3);
  add_deconv(d, c / 4, c / 4, 3);
  d->push_back(nn::Conv1d(nn::Conv1dOptions(c / 4, 4, 1)));
  dec = register_module("dec", d);
}

torch::Tensor Conv1D::forward(const WindowBatch& batch) {
  model_inputs::check_batch(batch, {true, false, true}, config_.past, config_.future, "Conv1D");
  // [B, T, C] -> [B, C, T]: channels over time.
  auto x = model_inputs::normalise_boxes(batch.past_boxes, batch.image_size).transpose(1, 2);
  auto o = model_inputs::normalise_flow(batch.past_flow, batch.image_size).transpose(1, 2);
  auto e = model_inputs::normalise_ego(batch.past_ego).transpose(1, 2);
  auto z = torch::cat({enc_X->forward(x), enc_O->forward(o), enc_ego->forward(e)}, 1);
  return dec->forward(z).transpose(1, 2).contiguous();
}

}  // namespace fvl

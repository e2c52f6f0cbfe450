#include "fvl/models/conv1d.hpp"

#include <algorithm>

#include <fmt/format.h>

#include "fvl/core/error.hpp"
#include "fvl/data/track.hpp"
#include "fvl/kernels/conv_kernels.hpp"
#include "fvl/models/inputs.hpp"
#include "fvl/models/registry.hpp"

namespace fvl {

namespace nn = torch::nn;

namespace {

// Yagi et al.'s Conv_BN: convolution, batch norm, ReLU.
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
  if (tau < 9 || delta < 1)
    throw InputError("Conv1D", fmt::format("needs at least 9 past frames (four kernel-3 convolutions) and one "
                                           "future frame, got past {} future {}",
                                           tau, delta));
  enc_X = register_module("enc_X", stream_encoder(4, c));
  enc_O = register_module("enc_O", stream_encoder(kFlowDim, c));
  enc_ego = register_module("enc_ego", stream_encoder(3, c));
  nn::Sequential block;
  add_conv(block, 3 * c, 2 * c, 1);
  add_conv(block, 2 * c, 2 * c, 1);
  inter = register_module("inter", block);
  nn::Sequential d;
  add_deconv(d, 2 * c, c, 3 + std::max(0, delta - tau));
  add_deconv(d, c, c / 2, 3);
  add_deconv(d, c / 2, c / 4, 3);
  add_deconv(d, c / 4, c / 4, 3);
  dec = register_module("dec", d);
  out = register_module("out", nn::Conv1d(nn::Conv1dOptions(c / 4, 4, 1)));
}

torch::Tensor Conv1D::forward(const WindowBatch& batch) {
  model_inputs::check_batch(batch, {true, false, true}, config_.past, config_.future, "Conv1D");
  auto x = model_inputs::normalise_boxes(batch.past_boxes, batch.image_size);  // [B, T, C]: frames of channels
  auto o = model_inputs::normalise_flow(batch.past_flow, batch.image_size);
  auto e = model_inputs::normalise_ego(batch.past_ego);
  if (!fused()) return forward_reference(x, o, e);
  auto z = torch::cat({run(enc_X, x), run(enc_O, o), run(enc_ego, e)}, 2);
  auto y = conv::conv1d(run(dec, run(inter, z)), out->weight, out->bias, false, precision());  // [B, max(tau, delta), 4]
  return y.narrow(1, 0, config_.future).contiguous();
}

torch::Tensor Conv1D::run(nn::Sequential& layers, torch::Tensor x) {
  for (const auto& m : layers->children()) {
    if (const auto* c = m->as<nn::Conv1dImpl>()) {
      x = conv::conv1d(x, c->weight, c->bias, false, precision());
    } else if (const auto* t = m->as<nn::ConvTranspose1dImpl>()) {
      x = conv::conv1d(x, t->weight, t->bias, true, precision());
    } else if (auto* bn = m->as<nn::BatchNorm1dImpl>()) {
      // Over frames and windows per channel: the same statistics as on [B, C, T].
      const auto shape = x.sizes().vec();
      x = bn->forward(x.reshape({-1, shape[2]})).view(shape);
    } else if (m->as<nn::ReLUImpl>()) {
      x = torch::relu(x);
    } else {
      throw std::logic_error("Conv1D: a layer the fused path does not know");
    }
  }
  return x;
}

torch::Tensor Conv1D::forward_reference(const torch::Tensor& x, const torch::Tensor& o, const torch::Tensor& e) {
  // [B, T, C] -> [B, C, T]: channels over time, as torch's layers take them.
  auto z = torch::cat({enc_X->forward(x.transpose(1, 2)), enc_O->forward(o.transpose(1, 2)),
                       enc_ego->forward(e.transpose(1, 2))}, 1);
  auto y = out->forward(dec->forward(inter->forward(z)));  // [B, 4, max(tau, delta)]
  return y.narrow(2, 0, config_.future).transpose(1, 2).contiguous();
}

namespace {

// Yagi et al.'s network: their released widths are hidden 128, fvl train's default for it.
class Conv1DFamily : public ModelFamily {
 public:
  std::string kind() const override { return "conv1d"; }
  std::string name() const override { return "Conv1D"; }
  ModelRole role() const override { return ModelRole::Learned; }
  int order() const override { return 20; }
  const std::vector<Member>& members() const override {
    static const std::vector<Member> m = {{"conv1d", "Conv1D"}};
    return m;
  }
  int default_hidden() const override { return 128; }
  ModelConfig defaults(std::size_t) const override {
    ModelConfig c;
    c.kind = kind();
    c.hidden = default_hidden();
    return c;
  }
  ModelInputs inputs(const ModelConfig&) const override { return {true, false, true}; }
  // min_past 0: the convolutions take whole windows of tau frames.
  std::shared_ptr<FutureModel> make(const ModelConfig& c) const override { return std::make_shared<Conv1D>(c); }
};

const RegisterModelFamily<Conv1DFamily> conv1d_registered;

}  // namespace

}  // namespace fvl

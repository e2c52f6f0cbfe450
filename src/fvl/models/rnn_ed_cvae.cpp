#include "fvl/models/rnn_ed_cvae.hpp"

#include <cmath>

#include <fmt/format.h>

#include "fvl/core/error.hpp"
#include "fvl/core/setting.hpp"
#include "fvl/models/registry.hpp"

namespace fvl {

namespace {

// Linear(in, hidden), ReLU, Linear(hidden, 2 latent): a Gaussian's mean and log variance.
torch::nn::Sequential gaussian_head(int in, int hidden, int latent) {
  return torch::nn::Sequential(torch::nn::Linear(in, hidden), torch::nn::ReLU(), torch::nn::Linear(hidden, 2 * latent));
}

RnnEdCvae::Gaussian split(const torch::Tensor& t) {
  auto halves = t.chunk(2, -1);
  // Bounded log variance: a collapsed or exploding sigma would give inf or NaN in KL.
  return {halves[0], halves[1].clamp(-12.0, 8.0)};
}

}  // namespace

RnnEdCvae::RnnEdCvae(const ModelConfig& config) : config_(config) {
  const int h = config.hidden, zd = config.cvae.latent;
  rnn_ed = register_module("rnn_ed", std::make_shared<RnnEd>(config));
  prior_net = register_module("prior", gaussian_head(h, h, zd));
  phi_F = register_module("phi_F", torch::nn::Linear(4, h));
  future_encoder = register_module(
      "future_encoder", torch::nn::GRU(torch::nn::GRUOptions(h, h).batch_first(true).bidirectional(true)));
  posterior_net = register_module("posterior", gaussian_head(3 * h, h, zd));
  phi_z = register_module("phi_z", torch::nn::Linear(h + zd, h));
}

RnnEdCvae::Gaussian RnnEdCvae::prior(const torch::Tensor& H) { return split(prior_net->forward(H)); }

RnnEdCvae::Gaussian RnnEdCvae::posterior(const torch::Tensor& H, const torch::Tensor& future_offsets) {
  auto u = torch::relu(phi_F(future_offsets * kOffsetScale));  // [N, delta, hidden]
  auto h_n = std::get<1>(future_encoder->forward(u));           // [2, N, hidden]: both directions
  return split(posterior_net->forward(torch::cat({H, h_n[0], h_n[1]}, 1)));
}

torch::Tensor RnnEdCvae::kl_divergence(const Gaussian& q, const Gaussian& p) {
  // KL(N(mq, vq) || N(mp, vp)) = 1/2 sum(log vp - log vq + (vq + (mq - mp)^2) / vp - 1).
  const auto d = q.mean - p.mean;
  return 0.5 * (p.log_var - q.log_var + (q.log_var.exp() + d * d) * (-p.log_var).exp() - 1).sum(-1);
}

torch::Tensor RnnEdCvae::decode_latent(const torch::Tensor& H, const torch::Tensor& z, const torch::Tensor& e) {
  const auto M = z.size(0), N = H.size(0);
  const auto Hz = torch::relu(phi_z(torch::cat({H.unsqueeze(0).expand({M, N, H.size(1)}), z}, 2))).reshape({M * N, -1});
  torch::Tensor ez;
  if (e.defined()) ez = e.unsqueeze(0).expand({M, N, e.size(1), e.size(2)}).reshape({M * N, e.size(1), e.size(2)});
  return rnn_ed->decode(Hz, ez).view({M, N, config_.future, 4});
}

torch::Tensor RnnEdCvae::decode(const torch::Tensor& H, const torch::Tensor& e) {
  return decode_latent(H, prior(H).mean.unsqueeze(0), e).squeeze(0);
}

torch::Tensor RnnEdCvae::decode_samples(const torch::Tensor& H, const torch::Tensor& e, int k, torch::Generator& generator) {
  if (k < 1) throw std::invalid_argument(fmt::format("{}: {} samples", config_.display_name(), k));
  const Gaussian p = prior(H);
  const auto eps = torch::randn({k, H.size(0), config_.cvae.latent}, generator, H.options());
  const auto z = p.mean.unsqueeze(0) + (0.5 * p.log_var).exp().unsqueeze(0) * eps;
  if (config_.cvae.spread == 1) return decode_latent(H, z, e);
  // The best guess the futures spread about, in the samples' decoder pass rather than a second one.
  const auto all = decode_latent(H, torch::cat({p.mean.unsqueeze(0), z}), e);  // [1 + k, N, delta, 4]
  const auto best = all.narrow(0, 0, 1);
  return best + config_.cvae.spread * (all.narrow(0, 1, k) - best);
}

void RnnEdCvae::set_spread(double spread) {
  if (!(spread > 0 && std::isfinite(spread)))
    throw std::invalid_argument(fmt::format("{}: spread {} is not a positive number", config_.display_name(), spread));
  config_.cvae.spread = spread;
}

torch::Tensor RnnEdCvae::forward(const WindowBatch& batch) {
  const auto in = rnn_ed->normalised_inputs(batch);
  return decode(rnn_ed->encode(in.x, in.o), in.e);
}

torch::Tensor RnnEdCvae::sample(const WindowBatch& batch, int k, torch::Generator& generator) {
  const auto in = rnn_ed->normalised_inputs(batch);
  return decode_samples(rnn_ed->encode(in.x, in.o), in.e, k, generator);
}

WindowLoss RnnEdCvae::training_loss(const WindowBatch& batch, const torch::Tensor& target, Loss loss) {
  if (loss != Loss::Euclidean)
    throw InputError(setting("loss"), fmt::format("{} trains on the Euclidean loss plus KL (a sum per window); {} "
                                                  "takes a square root of the mean, which a KL term cannot join",
                                                  config_.display_name(), setting("loss", to_string(loss))));
  const auto in = rnn_ed->normalised_inputs(batch);
  const auto H = rnn_ed->encode(in.x, in.o);
  const Gaussian p = prior(H), q = posterior(H, target);
  const int M = config_.cvae.train_samples;
  const auto B = H.size(0);
  // z_m ~ q by reparameterisation, from torch's generator (the trainer seeds and saves it).
  const auto z = q.mean.unsqueeze(0) + (0.5 * q.log_var).exp().unsqueeze(0) * torch::randn({M, B, config_.cvae.latent}, H.options());
  const auto offsets = decode_latent(H, z, in.e);  // [M, B, delta, 4]
  const WindowLoss rec = offset_loss(loss, offsets.reshape({M * B, config_.future, 4}),
                                     target.unsqueeze(0).expand({M, B, config_.future, 4}).reshape({M * B, config_.future, 4}));
  // Best of the M reconstructions per window (M = 1: the reconstruction itself).
  const auto [best, index] = rec.per_window.view({M, B}).min(0);
  WindowLoss out;
  out.per_window = best + config_.cvae.kl_weight * kl_divergence(q, p);
  out.offsets = offsets.gather(0, index.view({1, B, 1, 1}).expand({1, B, config_.future, 4})).squeeze(0);
  return out;
}

namespace {

// CVAE-X, -XE, -XO, -XOE: RNN-ED's members with a latent; its own keys "latent", "kl_weight",
// "train_samples".
class RnnEdCvaeFamily : public RnnEdVariantFamily {
 public:
  std::string kind() const override { return "rnn_ed_cvae"; }
  std::string name() const override { return "CVAE"; }
  int order() const override { return 35; }  // after RNN-ED, whose encoders and decoder it reuses
  bool streams() const override { return true; }  // RnnEdCvae is a StreamingModel
  const std::vector<Member>& members() const override {
    static const std::vector<Member> m = {
        // The demo trains the two the many-futures results are about (docs/RESULTS.md).
        {"cvae-x", "CVAE-X"}, {"cvae-xe", "CVAE-XE", false}, {"cvae-xo", "CVAE-XO", false}, {"cvae-xoe", "CVAE-XOE"}};
    return m;
  }
  void write_keys(const ModelConfig& c, nlohmann::json& j) const override {
    RnnEdVariantFamily::write_keys(c, j);
    j["latent"] = c.cvae.latent;
    j["kl_weight"] = c.cvae.kl_weight;
    j["train_samples"] = c.cvae.train_samples;
    if (c.cvae.spread != 1) j["spread"] = c.cvae.spread;  // absent: 1 (the files of before it existed)
  }
  void read_keys(ModelConfig& c, const nlohmann::json& j, const std::string& where) const override {
    RnnEdVariantFamily::read_keys(c, j, where);
    auto positive_int = [&](const char* key) {
      if (!j.contains(key) || !j.at(key).is_number_integer() || j.at(key).get<long long>() < 1 ||
          j.at(key).get<long long>() > (1 << 16))
        throw InputError(where + ":" + key, "missing or not an integer in 1 .. 65536");
      return j.at(key).get<int>();
    };
    c.cvae.latent = positive_int("latent");
    c.cvae.train_samples = positive_int("train_samples");
    if (!j.contains("kl_weight") || !j.at("kl_weight").is_number() || !(j.at("kl_weight").get<double>() >= 0))
      throw InputError(where + ":kl_weight", "missing or not a non-negative number");
    c.cvae.kl_weight = j.at("kl_weight").get<double>();
    if (j.contains("spread")) {
      if (!j.at("spread").is_number() || !(j.at("spread").get<double>() > 0) || !std::isfinite(j.at("spread").get<double>()))
        throw InputError(where + ":spread", "not a positive number");
      c.cvae.spread = j.at("spread").get<double>();
    }
  }
  std::shared_ptr<FutureModel> make(const ModelConfig& c) const override { return std::make_shared<RnnEdCvae>(c); }
};

const RegisterModelFamily<RnnEdCvaeFamily> rnn_ed_cvae_registered;

}  // namespace

}  // namespace fvl

#pragma once
// CVAE-X, -XE, -XO, -XOE: RNN-ED (rnn_ed.hpp) with a conditional-VAE latent between its encoders
// and its decoder, so that it draws many futures per window instead of one (BiTraP, Yao et al.
// 2021, "BiTraP: Bi-directional Pedestrian Trajectory Prediction with Multi-modal Goal
// Estimation", on RNN-ED's streams). The same inputs and causality as RNN-ED: X and O up to t0,
// the planned future ego-motion E the only input from the future; the true future Y enters only
// the recognition net, in training.
//
//   H            = RNN-ED's fused encoder state (encode(): phi_H(Average(h^X_t0, h^O_t0)))
//   prior        p(z | H)    = N(mu_p, diag sigma_p^2),  [mu_p, log sigma_p^2] = MLP_p(H)
//   recognition  q(z | H, Y) = N(mu_q, diag sigma_q^2),  [mu_q, log sigma_q^2] = MLP_q([H, h^F])
//                h^F: a bidirectional GRU over phi_F(kOffsetScale * (Y_{t0+i} - X_t0) / (W, H, W, H)),
//                its two final states
//   decoder      RNN-ED's decoder from H_z = ReLU(phi_z([H, z])) in place of H (its first state and,
//                through phi_Y, its first input), with E as in RNN-ED
//   MLP: Linear(., hidden), ReLU, Linear(hidden, 2 latent); z of `latent` dimensions (32).
//
// Training (training_loss()): the negative ELBO per window with a weight on the KL term,
//   L = min_{m = 1..M} rec(Yhat(z_m), Y) + kl_weight * KL(q || p),   z_m ~ q(z | H, Y)
// rec = the Euclidean offset loss (models/loss.hpp: the mean over the steps of the 4-d error
// norm). M = train_samples; M = 1 is the standard CVAE objective (Kingma et al. 2014), M > 1
// BiTraP's best-of-many reconstruction, which spreads the samples wider (better best-of-K, worse
// single samples). Why kl_weight is small (default 5e-4): the Euclidean loss per window is of the
// order of the error, ~0.005 in normalised offsets, while KL is in nats; read as a Laplace
// likelihood summed over the delta = 10 steps at that scale, -log p = 10 rec / 0.005, i.e. a KL
// weight of 1 / 2000 against the mean. A larger weight collapses q onto p (every sample alike).
//
// forward() is the model's single best guess, the decoder at the prior mean z = mu_p, so
// validation, the trainer's best epoch and every caller of a deterministic model keep working;
// sample() draws K futures z_k = mu_p + sigma_p eps_k, eps_k ~ N(0, I) from the caller's generator,
// decoded in one batch of K x B, then spread about the best guess Y_mu: Y_mu + s (Y_k - Y_mu), s
// the "spread" (1: as drawn; fvl train chooses it on held-out videos, eval/calibration.hpp). The
// encoders and the decoder run RNN-ED's fused kernels.
//
// Online it streams as RNN-ED does (StreamingModel): RNN-ED's encoder steps and fusion to H, then
// decode() at the prior mean or decode_samples() from the prior, so the online predictor keeps a
// track's encoder states and draws its futures per frame from them.

#include <memory>

#include "fvl/models/model.hpp"
#include "fvl/models/rnn_ed.hpp"

namespace fvl {

class RnnEdCvae : public FutureModel, public StreamingModel {
 public:
  /// Future offsets are O(0.01 .. 0.1) of the image; the recognition net reads them x10.
  static constexpr double kOffsetScale = 10.0;

  explicit RnnEdCvae(const ModelConfig& config);

  /// Normalised offsets [B, delta, 4] at the prior mean of z.
  torch::Tensor forward(const WindowBatch& batch) override;
  /// The negative ELBO per window (header comment); `loss` must be Euclidean.
  WindowLoss training_loss(const WindowBatch& batch, const torch::Tensor& target, Loss loss) override;
  bool stochastic() const override { return true; }
  /// K futures, normalised offsets [K, B, delta, 4].
  torch::Tensor sample(const WindowBatch& batch, int k, torch::Generator& generator) override;
  void set_spread(double spread) override;
  const ModelConfig& config() const override { return config_; }
  /// RNN-ED's encoders and decoder run at `precision`; the recognition and prior networks (small,
  /// libtorch's own layers) in fp32.
  void set_precision(kernels::Precision precision) override {
    FutureModel::set_precision(precision);
    rnn_ed->set_precision(precision);
  }

  /// A diagonal Gaussian over z: mean and log variance, [..., latent].
  struct Gaussian {
    torch::Tensor mean, log_var;
  };
  /// p(z | H), H [N, hidden].
  Gaussian prior(const torch::Tensor& H);
  /// q(z | H, Y) from the true future offsets [N, delta, 4] (normalised, target_offsets()).
  Gaussian posterior(const torch::Tensor& H, const torch::Tensor& future_offsets);
  /// KL(q || p) per row, [N].
  static torch::Tensor kl_divergence(const Gaussian& q, const Gaussian& p);
  /// The decoder for each z of [M, N, latent] from H [N, hidden] and E [N, delta, 3] (undefined
  /// without E): normalised offsets [M, N, delta, 4].
  torch::Tensor decode_latent(const torch::Tensor& H, const torch::Tensor& z, const torch::Tensor& e);

  // --- StreamingModel: RNN-ED's encoder steps and fusion, then the latent -----------------------
  int state_size() const override { return rnn_ed->state_size(); }
  bool reads_box_velocity() const override { return rnn_ed->reads_box_velocity(); }
  torch::Tensor encode_step(Stream stream, const torch::Tensor& h, const torch::Tensor& input) override {
    return rnn_ed->encode_step(stream, h, input);
  }
  torch::Tensor fuse(const torch::Tensor& h_x, const torch::Tensor& h_o) override { return rnn_ed->fuse(h_x, h_o); }
  /// At the prior mean: [N, delta, 4], as forward().
  torch::Tensor decode(const torch::Tensor& H, const torch::Tensor& e) override;
  /// K futures from the prior, [K, N, delta, 4], as sample().
  torch::Tensor decode_samples(const torch::Tensor& H, const torch::Tensor& e, int k, torch::Generator& generator) override;

  /// RNN-ED's encoders and decoder (its variant's streams).
  std::shared_ptr<RnnEd> rnn_ed;
  torch::nn::Sequential prior_net{nullptr}, posterior_net{nullptr};
  torch::nn::Linear phi_F{nullptr}, phi_z{nullptr};
  torch::nn::GRU future_encoder{nullptr};

 private:
  ModelConfig config_;
};

}  // namespace fvl

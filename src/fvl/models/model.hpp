#pragma once
// Learned models: a torch module that maps a batch of windows (pixels) to the future box offsets
// relative to the last observed box, normalised by the image size (the paper's
// Y_{t0+i} - X_{t0} = phi_out(h_{t0+i}), "in normalised image units"). Normalisation lives inside
// the model, so a checkpoint carries everything needed to use it.

#include <memory>
#include <string>

#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include "fvl/data/window.hpp"
#include "fvl/models/loss.hpp"
#include "fvl/models/predictor.hpp"

namespace fvl {

/// Which input streams an RNN-ED uses: X boxes, O flow, E planned ego-motion.
enum class Variant { X, XE, XO, XOE };
bool uses_flow(Variant v);
bool uses_ego(Variant v);
/// "x", "xe", "xo", "xoe" (any case) <-> Variant; errors name `where` and the bad value.
Variant parse_variant(const std::string& s, const std::string& where = "variant");
std::string to_string(Variant v);

/// RNN-ED's architecture choices the paper does not state. Fvl: tanh GRU candidates, phi_Y(H)
/// as the decoder's first input, a linear phi_out. Keras: what the authors' released Keras code
/// does (MoonBlvd/fvl-ICRA2019, models/RNN_ED_late_fusion.py): GRU(activation='relu'), a zero
/// first decoder input, Dense(4, activation='tanh') as the output layer.
enum class RnnEdArch { Fvl, Keras };
/// "fvl", "keras" (any case) <-> RnnEdArch; errors name `where` and the bad value.
RnnEdArch parse_rnn_ed_arch(const std::string& s, const std::string& where);
std::string to_string(RnnEdArch a);

/// What RNN-ED's box encoder reads each frame. Position: the box X_t, as in the paper.
/// PositionVelocity: X_t and its per-frame change, [X_t, kVelocityScale * (X_t - X_{t-1})]
/// (models/inputs.hpp, box_features()), so that a standing or steadily moving car is read
/// directly rather than as a difference of nearly equal inputs.
enum class BoxInput { Position, PositionVelocity };
/// "position", "position+velocity" (any case) <-> BoxInput; errors name `where` and the bad value.
BoxInput parse_box_input(const std::string& s, const std::string& where);
std::string to_string(BoxInput b);

class ModelFamily;

/// The sampling model's settings (the rnn_ed_cvae family's keys; models/rnn_ed_cvae.hpp says why
/// these defaults).
struct CvaeSettings {
  int latent = 32;          ///< the size of z ("latent")
  double kl_weight = 5e-4;  ///< the weight of KL(q || p) against the reconstruction ("kl_weight")
  int train_samples = 1;    ///< reconstructions per window in training, the best of them counted ("train_samples")
  /// The sampled futures' spread about the best guess ("spread", absent: 1, as drawn): each
  /// sample's offsets Y_k become Y_mu + spread (Y_k - Y_mu), Y_mu the decoder at the prior mean.
  /// fvl train sets it on the held-out videos so the 90% region holds 90% of the true futures
  /// (eval/calibration.hpp).
  double spread = 1;
};

/// A learned box model: its family (models/registry.hpp), that family's settings, its size, and
/// (as a Horizon) the tau and delta it is trained for.
struct ModelConfig : Horizon {
  std::string kind = "rnn_ed";     ///< the family's kind: the checkpoints' model "kind" ("rnn_ed", "conv1d")
  Variant variant = Variant::XOE;  ///< RNN-ED's streams (the rnn_ed family's key "variant")
  int hidden = 512;                ///< GRU hidden size (rnn_ed) / channel width (conv1d)
  RnnEdArch arch = RnnEdArch::Fvl; ///< RNN-ED's architecture (the rnn_ed family's key "arch"; absent: Fvl)
  BoxInput box_input = BoxInput::Position;  ///< RNN-ED's and the CVAE's box input (key "box_input"; absent: Position)
  CvaeSettings cvae;               ///< the sampling model's (the rnn_ed_cvae family's keys)

  /// The registered family of `kind`; std::logic_error for a kind no learned family has.
  const ModelFamily& family() const;
  /// The inputs the model reads (its family says): O; the planned future ego-motion E
  /// (RNN-ED-XE/XOE); the past ego-motion (Conv1D).
  bool reads_flow() const;
  bool reads_planned_ego() const;
  bool reads_past_ego() const;
  /// Table row name: "RNN-ED-XOE", "Conv1D".
  std::string display_name() const;
  /// "xoe", "conv1d": the name `--model` and `--models` take.
  std::string cli_name() const;
  /// The family's defaults for a --model name (a learned model's CLI or table name, any case):
  /// Conv1D at Yagi's width 128, RNN-ED at the paper's 512; tau = delta = 10. An InputError
  /// listing the learned models for another name.
  static ModelConfig defaults(const std::string& name);
  /// The same with the sizes given (each checked positive).
  static ModelConfig from_cli_name(const std::string& name, int hidden, int past, int future);
  /// {"kind", "hidden", "past", "future"} and the family's own keys.
  nlohmann::json to_json() const;
  static ModelConfig from_json(const nlohmann::json& j, const std::string& where);
};

class FutureModel : public torch::nn::Module {
 public:
  /// Normalised offsets [B, delta, 4]: (Y - X_{t0}) / (W, H, W, H). The model's single best
  /// guess (a sampling model's deterministic mode), which validation and Table II use.
  virtual torch::Tensor forward(const WindowBatch& batch) = 0;
  virtual const ModelConfig& config() const = 0;
  /// What training minimises on a mini-batch whose targets are target_offsets(batch): a family
  /// with an objective of its own (a sampling model's KL term) overrides it. Default:
  /// offset_loss(loss, forward(batch), target).
  virtual WindowLoss training_loss(const WindowBatch& batch, const torch::Tensor& target, Loss loss);
  /// Whether sample() draws different futures; false: its K futures are K copies of forward().
  virtual bool stochastic() const { return false; }
  /// K futures, normalised offsets [K, B, delta, 4], drawn with `generator` (the same generator
  /// state gives the same samples). Default: forward() repeated.
  virtual torch::Tensor sample(const WindowBatch& batch, int k, torch::Generator& generator);
  /// A sampling model's spread of its futures about its best guess (CvaeSettings::spread; its
  /// config() says it from then on). std::logic_error for a model that does not sample.
  virtual void set_spread(double spread);

  /// Whether forward() runs fvl's fused kernels (default: kernels/gru_kernels.hpp,
  /// kernels/conv_kernels.hpp) or the plain libtorch modules (to compare them; same parameters,
  /// same function).
  void set_fused(bool fused) { fused_ = fused; }
  bool fused() const { return fused_; }
  /// The operands of the fused kernels' matrix products (kernels/gemm.hpp): bf16 with fp32
  /// accumulation, or fp32 (default). The parameters, their gradients, the optimizer's state, the
  /// gate nonlinearities and the checkpoints stay fp32 either way; where kernels::bf16() is off,
  /// Bf16 runs as Fp32. A family whose parts are models of their own passes it on.
  virtual void set_precision(kernels::Precision precision) { precision_ = precision; }
  kernels::Precision precision() const { return precision_; }

 private:
  bool fused_ = true;
  kernels::Precision precision_ = kernels::Precision::Fp32;
};

/// Builds an untrained model (its family's factory; weights from the current torch seed).
std::shared_ptr<FutureModel> make_model(const ModelConfig& config);

/// The training target: (Y - X_{t0}) / (W, H, W, H), [B, delta, 4].
torch::Tensor target_offsets(const WindowBatch& batch);
/// Normalised offsets back to boxes in pixels, [B, delta, 4].
torch::Tensor offsets_to_boxes(const torch::Tensor& offsets, const WindowBatch& batch);

/// A trained model as a row of Table II.
class LearnedPredictor : public Predictor {
 public:
  explicit LearnedPredictor(std::shared_ptr<FutureModel> model);
  std::string name() const override;
  bool uses_flow() const override;
  bool uses_ego() const override;
  bool uses_planned_ego() const override;
  int trained_past() const override { return model_->config().past; }
  int trained_future() const override { return model_->config().future; }
  int min_past() const override;
  std::shared_ptr<StreamingModel> streaming_model() const override;
  void set_precision(kernels::Precision precision) override { model_->set_precision(precision); }
  torch::Tensor predict(const WindowBatch& batch, int future) override;
  bool stochastic() const override { return model_->stochastic(); }
  torch::Tensor predict_samples(const WindowBatch& batch, int future, int k, torch::Generator& generator) override;
  const std::shared_ptr<FutureModel>& model() const { return model_; }

 private:
  std::shared_ptr<FutureModel> model_;
};

}  // namespace fvl

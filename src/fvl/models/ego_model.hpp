#pragma once
// The future ego-motion predictor: what a car without a planner feeds RNN-ED-XE/XOE instead of
// the planned ego-motion E. From the camera car's past tau poses, each in its vehicle frame at
// t0 (WindowBatch::past_ego: causal, frames t0-tau+1 .. t0 only), it predicts
// E_{t0+1..t0+delta} = [yaw, x, z] of the car at t0+i in that frame: the paper's E exactly as
// planned_ego_motion() (geometry/ego_motion.hpp) computes it from recorded poses, which is its
// training target.
//
// EgoGru, a GRU encoder-decoder in the style of RNN-ED (rnn_ed.hpp), all phi linear + ReLU but
// phi_out:
//   input     u_t = [p_t, 10 (p_t - p_{t-1})]   p_t = the normalised pose at t in the frame at t0
//             (models/inputs.hpp: yaw, x / 10 m, z / 10 m), its per-frame change (zero at the
//             first frame) scaled to O(1) (1 m per frame = 0.1 units)
//   encoder   h_t = GRU_enc(phi_in(u_t), h_{t-1}) over t0-tau+1 .. t0 from h = 0
//   decoder   h_{t0} = phi_H(h_enc),  h_{t0+i} = GRU_dec(phi_Y(h_{t0+i-1}), h_{t0+i-1})
//   output    E_{t0+i} = CV_{t0+i} + phi_out(h_{t0+i})   (normalised units)
// CV is the constant-velocity-and-yaw-rate extrapolation of the same past (the baseline below):
// the network learns a correction to it (a car slowing before a turn, turning in, stopping),
// and phi_out starts at zero, so an untrained model is that baseline. Without the residual the
// network would first have to learn integration of a speed it can only read off the poses.
//
// Parameters, H = hidden: phi_in 7H, GRU_enc and GRU_dec 6H^2 + 6H each, phi_H and phi_Y H^2 + H
// each, phi_out 3H + 3: 14 H^2 + 24 H + 3 (H = 64: 58,883).
//
// Baselines (EgoPredictor below): constant velocity and yaw rate (the mean per-frame motion over
// the observed tau - 1 steps, each in the vehicle frame of its start, continued delta frames) and
// zero motion (the car stands still: E = 0).

#include <memory>
#include <string>

#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include "fvl/data/window.hpp"

namespace fvl {

/// The ego-motion predictor's size and (as a Horizon) the tau and delta it is trained for.
struct EgoConfig : Horizon {
  int hidden = 64;              ///< GRU hidden size

  /// "Ego-GRU": its row name in tables.
  static constexpr const char* kDisplayName = "Ego-GRU";
  /// "ego": the model kind its checkpoints record, which tells them from the box models'.
  static constexpr const char* kKind = "ego";
  /// "Ego-GRU hidden 64" (and past/future when not 10/10).
  std::string describe() const;
  /// {"kind": "ego", "hidden", "past", "future"}: the "model" of its checkpoint header.
  nlohmann::json to_json() const;
  static EgoConfig from_json(const nlohmann::json& j, const std::string& where);
};

/// Constant velocity and yaw rate: the mean per-frame motion over the past (each step in the
/// vehicle frame at its start, geometry's relative_motion) repeated `future` times and composed
/// as compose_planned_ego_motion() does. past_ego [B, T, 3] raw units (T = 1: no motion, E = 0);
/// returns E [B, future, 3]. Exact when the car moved at one speed and yaw rate.
torch::Tensor constant_velocity_ego(const torch::Tensor& past_ego, int future);

class EgoModel : public torch::nn::Module {
 public:
  explicit EgoModel(const EgoConfig& config);
  /// past_ego [B, T, 3] raw (yaw rad, x, z m; T = tau in training, fewer while an online video
  /// warms up) -> E [B, delta, 3] raw.
  torch::Tensor forward(const torch::Tensor& past_ego);
  /// The same in normalised units (what the loss sees).
  torch::Tensor forward_normalised(const torch::Tensor& past_ego);
  const EgoConfig& config() const { return config_; }

  torch::nn::Linear phi_in{nullptr}, phi_H{nullptr}, phi_Y{nullptr}, phi_out{nullptr};
  torch::nn::GRUCell gru_enc{nullptr}, gru_dec{nullptr};

 private:
  EgoConfig config_;
};

/// Anything that gives E from the past poses: the model and the baselines, for `fvl eval`'s
/// ego-motion table and the consumers of E (models/ego_source.hpp).
class EgoPredictor {
 public:
  virtual ~EgoPredictor() = default;
  virtual std::string name() const = 0;
  /// name() and, for a learned one, its size ("Ego-GRU hidden 64").
  virtual std::string describe() const { return name(); }
  /// tau the predictor was trained on (0: any)
  virtual int past() const { return 0; }
  /// delta it predicts (0: any)
  virtual int future() const { return 0; }
  /// past_ego [B, T, 3] -> E [B, future, 3], raw units, without gradients.
  virtual torch::Tensor predict(const torch::Tensor& past_ego, int future) = 0;
};

class ConstantVelocityEgo : public EgoPredictor {
 public:
  std::string name() const override { return "ConstVel"; }
  torch::Tensor predict(const torch::Tensor& past_ego, int future) override;
};

class ZeroEgo : public EgoPredictor {
 public:
  std::string name() const override { return "Zero"; }
  torch::Tensor predict(const torch::Tensor& past_ego, int future) override;
};

class LearnedEgo : public EgoPredictor {
 public:
  explicit LearnedEgo(std::shared_ptr<EgoModel> model, std::string name = EgoConfig::kDisplayName);
  std::string name() const override { return name_; }
  std::string describe() const override { return model_->config().describe(); }
  int past() const override { return model_->config().past; }
  int future() const override { return model_->config().future; }
  /// Throws InputError when `future` is not the model's delta.
  torch::Tensor predict(const torch::Tensor& past_ego, int future) override;
  const std::shared_ptr<EgoModel>& model() const { return model_; }

 private:
  std::shared_ptr<EgoModel> model_;
  std::string name_;
};

}  // namespace fvl

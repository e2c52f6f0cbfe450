#pragma once
// RNN-ED, the paper's multi-stream GRU encoder-decoder (Method, equations named as there):
//
//   encoders  h^X_t = GRU_X(phi_X(X_{t-1}), h^X_{t-1}),   h^O_t = GRU_O(phi_O(O_{t-1}), h^O_{t-1})
//             over the tau observed frames t0-tau+1 .. t0 in order, from h_0 = 0;
//   fusion    H = phi_H(Average(h^X_{t0}, h^O_{t0}))             (X-only: H = phi_H(h^X_{t0}))
//   decoder   h^Y_{t0} = H,
//             h^Y_{t0+i} = GRU_Y(f(h^Y_{t0+i-1}, E_{t0+i}), h^Y_{t0+i-1}),   i = 1 .. delta
//             f(h, E)   = Average(phi_Y(h), phi_e(E))                  (without E: f = phi_Y(h))
//   output    Y_{t0+i} - X_{t0} = phi_out(h^Y_{t0+i})   in normalised image units.
//
// Every phi is linear + ReLU ("linear projections with ReLU activations"), except phi_out, which
// is linear: offsets are signed, and the paper is silent on its activation (the Python reference
// bounds it with tanh; a linear output has no saturation and the same value near 0).
// Decoder step i reads the ego pose at its target time t0+i (E_t, t > t0, "used as input to the
// trajectory decoding model"). GRU cells are PyTorch's (gates r, z, n; reset applied after the
// hidden projection, Keras's reset_after=True):
//   r = s(W_ir x + b_ir + W_hr h + b_hr),  z = s(W_iz x + b_iz + W_hz h + b_hz)
//   n = tanh(W_in x + b_in + r * (W_hn h + b_hn)),   h' = (1 - z) * n + z * h.
// config().arch = RnnEdArch::Keras makes the three choices of the authors' Keras code instead
// (model.hpp): n = ReLU(...) in every GRU, a zero first decoder input in place of phi_Y(H)
// (with E: Average(0, phi_e(E_{t0+1}))), and tanh(phi_out(h)).
// config().box_input = BoxInput::PositionVelocity gives phi_X the box and its per-frame change,
// phi_X([X_{t-1}, dX_{t-1}]) (inputs.hpp, box_features()), instead of the box alone.
// Inputs are normalised inside the model (inputs.hpp); the four variants X, XE, XO, XOE are one
// implementation whose unused streams are simply not built.
//
// Parameters, H = hidden (hand-computed in tests/test_models_rnn_ed.cpp):
//   phi_X 5H (9H with the velocity input: +4H), phi_O 51H, each GRU 6H^2 + 6H, phi_H H^2 + H, phi_Y H^2 + H, phi_e 4H, phi_out 4H + 4
//   X   14 H^2 + 23 H + 4   (H = 512: 3,681,796)     XE  14 H^2 + 27 H + 4  (3,683,844)
//   XO  20 H^2 + 80 H + 4   (H = 512: 5,283,844)     XOE 20 H^2 + 84 H + 4  (5,285,892)
//
// Two paths compute the same function from the same parameters:
//  - forward_reference(): plain libtorch modules (nn::GRUCell per step) and autograd; the
//    definition the tests hold the fast path to.
//  - forward(): the fast path (gru_kernels.hpp): the encoder input projections of all steps in
//    one matrix product, fused gate arithmetic, the decoder's h @ [W_Y; W_hh]^T in one product,
//    a hand-written backward that accumulates the weight gradients in one product over all steps,
//    and the batch split across the compute threads.
//
// Online use: one encoder step per stream per frame from kept hidden states, then the decoder,
// batched over the N live tracks, under torch::InferenceMode (nothing is saved for backward):
//
//   torch::InferenceMode guard;
//   auto x = model_inputs::normalise_boxes(boxes_t.unsqueeze(1), image_size).squeeze(1);  // [N, 4]
//   h_x = model.encode_step(RnnEd::Stream::X, h_x, x);      // h_x [N, hidden], zeros for a new track
//   h_o = model.encode_step(RnnEd::Stream::O, h_o, o);      // -O variants
//   auto offsets = model.decode(model.fuse(h_x, h_o), e);   // e [N, delta, 3] normalised, -E variants
//
// After tau frames of a track this equals forward() on its window (tests/test_models_gru_kernels
// checks it). Beyond tau frames the kept state summarises the whole track, while training saw
// windows of exactly tau frames from h = 0; a predictor that wants exactly the training input
// re-runs encode() on the last tau frames instead (tau steps per stream per frame). The weights
// stay packed between calls (they change only with the parameters); `fvl bench predict` measures
// both ways ("online frame" and "window") for 1, 10 and 20 tracks.

#include <array>
#include <memory>

#include "fvl/kernels/gru_kernels.hpp"
#include "fvl/models/model.hpp"
#include "fvl/models/registry.hpp"

namespace fvl {

class RnnEd : public FutureModel, public StreamingModel {
 public:
  using Stream = StreamingModel::Stream;

  explicit RnnEd(const ModelConfig& config);

  /// Normalised offsets [B, delta, 4], fast path (unless set_fused(false)).
  torch::Tensor forward(const WindowBatch& batch) override;
  /// The same through plain libtorch modules and autograd.
  torch::Tensor forward_reference(const WindowBatch& batch);
  // fused() and precision() (FutureModel) apply to forward() and the stages below.
  const ModelConfig& config() const override { return config_; }

  // --- Stages on normalised inputs (inputs.hpp), batched over N windows or tracks ----------------
  /// Both encoders over the past, x [N, tau, 4] and o [N, tau, 50] (undefined without O), to H.
  torch::Tensor encode(const torch::Tensor& x, const torch::Tensor& o);
  /// One encoder step h^S_t = GRU_S(phi_S(input), h^S_{t-1}): h [N, hidden] (zeros for a new
  /// track), input [N, 4] (X; with the velocity input [N, 8], model_inputs::box_features_step)
  /// or [N, 50] (O); returns h^S_t [N, hidden].
  torch::Tensor encode_step(Stream stream, const torch::Tensor& h, const torch::Tensor& input) override;
  /// H = phi_H(Average(h^X, h^O)); h_o undefined for the variants without O.
  torch::Tensor fuse(const torch::Tensor& h_x, const torch::Tensor& h_o) override;
  /// The decoder from H [N, hidden] with the planned ego-motion e [N, delta, 3] (undefined without
  /// E): normalised offsets [N, delta, 4].
  torch::Tensor decode(const torch::Tensor& H, const torch::Tensor& e) override;

  /// Normalises the batch's inputs: X (box_features() of config().box_input), O (or undefined),
  /// E (or undefined).
  struct Inputs {
    torch::Tensor x, o, e;
  };
  Inputs normalised_inputs(const WindowBatch& batch) const;

  int hidden() const { return config_.hidden; }
  int state_size() const override { return config_.hidden; }
  bool reads_box_velocity() const override { return config_.box_input == BoxInput::PositionVelocity; }

  // The paper's modules; the O and E ones are empty (nullptr) in the variants without them.
  torch::nn::Linear phi_X{nullptr}, phi_O{nullptr}, phi_H{nullptr}, phi_Y{nullptr}, phi_e{nullptr},
      phi_out{nullptr};
  torch::nn::GRUCell gru_X{nullptr}, gru_O{nullptr}, gru_Y{nullptr};

 private:
  torch::Tensor decode_reference(const torch::Tensor& H, const torch::Tensor& e);
  torch::Tensor encode_reference(const torch::Tensor& x, const torch::Tensor& o);
  /// One GRU step of the reference path, with the candidate activation of config().arch.
  torch::Tensor gru_step_reference(torch::nn::GRUCell& g, const torch::Tensor& x,
                                   const torch::Tensor& h);
  /// phi_out, bounded by tanh in the Keras architecture.
  torch::Tensor output(const torch::Tensor& h);
  /// ReLU(phi(x)): through the fused kernels' layer (linear_kernels.hpp, in fp32) when `fast`,
  /// else through the module.
  torch::Tensor relu_of(torch::nn::Linear& phi, const torch::Tensor& x, bool fast);
  /// fuse() on either path.
  torch::Tensor fuse_with(const torch::Tensor& h_x, const torch::Tensor& h_o, bool fast);
  static gru::Cell cell(const torch::nn::GRUCell& g);
  bool keras() const { return config_.arch == RnnEdArch::Keras; }
  gru::Activation activation() const;

  ModelConfig config_;
  // Packed weights for the fused kernels, refreshed when the parameters change.
  std::shared_ptr<gru::WeightCache> cache_ = std::make_shared<gru::WeightCache>();
};

/// What the families on RNN-ED's streams share (RNN-ED itself, the CVAE of rnn_ed_cvae.hpp): one
/// member per Variant X, XE, XO, XOE in that order, the inputs and fewest past frames a variant
/// has, RNN-ED's width, and the configuration key "variant".
class RnnEdVariantFamily : public ModelFamily {
 public:
  static constexpr std::array<Variant, 4> kVariants = {Variant::X, Variant::XE, Variant::XO, Variant::XOE};
  ModelRole role() const override { return ModelRole::Learned; }
  int default_hidden() const override { return 512; }  // the paper's GRU size
  ModelConfig defaults(std::size_t member) const override;
  std::size_t member_of(const ModelConfig& config) const override;
  ModelInputs inputs(const ModelConfig& config) const override;
  int min_past(const ModelConfig& config) const override;
  void write_keys(const ModelConfig& config, nlohmann::json& j) const override;
  void read_keys(ModelConfig& config, const nlohmann::json& j, const std::string& where) const override;
};

}  // namespace fvl

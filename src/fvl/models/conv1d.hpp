#pragma once
// Conv1D, the convolution-deconvolution baseline of Yagi et al., "Future Person Localization in
// First-Person Videos" (CVPR 2018), as the paper adapts it: its location-scale and pose streams
// replaced by the past boxes X and the flow feature O, its ego-motion stream kept (the past
// ego-motion, poses of t0-tau+1 .. t0 in the frame of t0).
//
// Layers, C = config.hidden (must be a multiple of 4), lengths for tau = delta = 10:
//   per stream s in {X (4 ch), O (50 ch), ego (3 ch)}, over time (channels x frames):
//     Conv1d(in_s, C/4, 3) BN ReLU   10 -> 8
//     Conv1d(C/4,  C/2, 3) BN ReLU    8 -> 6
//     Conv1d(C/2,  C,   3) BN ReLU    6 -> 4
//     Conv1d(C,    C,   3) BN ReLU    4 -> 2
//   channel concatenation                      3C x 2
//   ConvTranspose1d(3C,  C,   k1) BN ReLU      2 -> 4    (k1 = delta - tau + 3; 3 here)
//   ConvTranspose1d(C,   C/2, 3)  BN ReLU      4 -> 6
//   ConvTranspose1d(C/2, C/4, 3)  BN ReLU      6 -> 8
//   ConvTranspose1d(C/4, C/4, 3)  BN ReLU      8 -> 10
//   Conv1d(C/4, 4, 1)                          -> [B, delta, 4] normalised offsets (linear)
// As Yagi et al.: kernel 3, no padding, batch normalisation and ReLU after every hidden layer,
// widths growing 1/4, 1/2, 1, 1 of C (their 32, 64, 128, 128 at C = 128). The first
// deconvolution's kernel absorbs delta != tau, so tau >= 9 and delta >= tau - 2.
// Inputs are normalised as for RNN-ED (inputs.hpp); boxes enter as normalised X.
//
// Parameters (BN weight and bias included; running statistics are buffers), q = C/4, stream
// input channels a in {4, 50, 3}:
//   stream   78 q^2 + 3 a q + 33 q           decoder  (48 k1 + 33) q^2 + 28 q + 4
//   total (tau = delta, k1 = 3)  411 q^2 + 298 q + 4:  C = 512: 6,771,972;  C = 128: 430,404
//   (comparable to RNN-ED-XOE's 5,285,892 at hidden 512; checked in tests/test_models_conv1d.cpp).
// BN: call eval() before predicting (LearnedPredictor does); train() uses batch statistics.

#include "fvl/models/model.hpp"

namespace fvl {

class Conv1D : public FutureModel {
 public:
  explicit Conv1D(const ModelConfig& config);
  torch::Tensor forward(const WindowBatch& batch) override;
  const ModelConfig& config() const override { return config_; }

 private:
  ModelConfig config_;
  torch::nn::Sequential enc_X{nullptr}, enc_O{nullptr}, enc_ego{nullptr}, dec{nullptr};
};

}  // namespace fvl

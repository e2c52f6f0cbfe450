#pragma once
// Conv1D, the convolution-deconvolution baseline of Yagi et al., "Future Person Localization in
// First-Person Videos" (CVPR 2018), in the configuration they released (takumayagi/fpl: the
// cnn_ego_pose_scale model with scripts/5fold.json's widths), as the paper (Yao et al.) adapts
// it: the location-scale stream reads the past boxes X, the pose stream the flow feature O, the
// ego-motion stream the past ego-motion (poses of t0-tau+1 .. t0 in the frame of t0).
//
// Layers, C = config.hidden (a multiple of 4), q = C/4; lengths for tau = delta = 10:
//   per stream s in {X (4 ch), O (50 ch), past ego (3 ch)}, channels x frames:
//     Conv1d(a_s, C/4, 3) BN ReLU    10 -> 8
//     Conv1d(C/4, C/2, 3) BN ReLU     8 -> 6
//     Conv1d(C/2, C,   3) BN ReLU     6 -> 4
//     Conv1d(C,   C,   3) BN ReLU     4 -> 2
//   channel concatenation                      3C x 2
//   inter: Conv1d(3C, 2C, 1) BN ReLU           2           (Yagi's inter_list [256])
//          Conv1d(2C, 2C, 1) BN ReLU           2
//   dec:   ConvTranspose1d(2C,  C,   k1) BN ReLU   2 -> 4  (k1 = 3 + max(0, delta - tau))
//          ConvTranspose1d(C,   C/2, 3)  BN ReLU   4 -> 6
//          ConvTranspose1d(C/2, C/4, 3)  BN ReLU   6 -> 8
//          ConvTranspose1d(C/4, C/4, 3)  BN ReLU   8 -> 10
//   out:   Conv1d(C/4, 4, 1)                        10 -> the first delta frames:
//          [B, delta, 4] normalised offsets (Y - X_t0) / (W, H, W, H), linear.
// Every convolution has kernel 3 (1 in the inter block and the output), stride 1, no padding;
// batch normalisation and ReLU follow every layer but the output.
//
// Widths: C is Yagi's deepest encoder width, so C = 128 is their released configuration exactly
// (encoders 32, 64, 128, 128; inter 256, 256; deconvolutions 128, 64, 32, 32; output from 32).
// fvl train --model conv1d trains that width unless --hidden is given (its family's default,
// registered in conv1d.cpp); --hidden 512, the paper's GRU size, makes every layer 4x wider.
//
// Parameters (BN weight and bias included; running statistics are buffers), stream input
// channels a in {4, 50, 3}:
//   stream  78 q^2 + 3 a q + 33 q     inter  160 q^2 + 48 q     dec+out  (32 k1 + 33) q^2 + 28 q + 4
//   total   (427 + 32 k1) q^2 + 346 q + 4;  tau >= delta (k1 = 3):  523 q^2 + 346 q + 4,
//           C = 128: 546,628 (Yagi's widths);  C = 512: 8,613,124
//   (checked layer by layer in tests/test_models_conv1d.cpp). Yagi et al.'s own model, with
//   their 3 + 36 + 6 input and 3 output channels, has 545,443.
//
// What still differs from Yagi et al., and why:
//  - The streams' inputs (the paper's adaptation): boxes (cx, cy, w, h), 4 channels, instead of
//    their location-scale (x, y, scale), 3; the 5x5 ROI-pooled flow, 50, instead of 18 pose
//    joints, 36; the past ego poses (yaw, x, z) in the frame of t0, 3, instead of their 6-D
//    per-frame structure-from-motion ego-motion.
//  - Normalisation: fixed scales (inputs.hpp) instead of their dataset mean and standard
//    deviation, and offsets in image units instead of standard deviations, so a checkpoint needs
//    no dataset statistics (model.hpp); the same for every fvl model.
//  - delta > tau: their network always outputs tau frames and keeps the first delta (so needs
//    delta <= tau); here the first deconvolution's kernel grows by delta - tau to reach delta
//    frames. delta <= tau is theirs (the first delta of tau frames). tau >= 9 (four kernel-3
//    convolutions leave tau - 8 >= 1 frames).
//  - Training is fvl's (train/trainer.hpp: the per-step Euclidean loss, Adam 0.0005, 40 epochs
//    as the paper says for its models), not theirs (mean squared error, Adam 0.001 halved at 5k,
//    10k and 15k of 17k iterations, weight decay 1e-4, batch 64); initial weights are PyTorch's
//    defaults, not Chainer's LeCun normal; batch-norm epsilon 1e-5 (Chainer 2e-5), same momentum
//    0.1.
//
// Per-horizon structure: the output frames are one position-wise linear map of the last
// deconvolution. Stride-1 transposed convolutions with kernel 3 overlap uniformly (every inner
// frame sums 3 taps, only the first two and last two frames of a layer 1 or 2), so they have no
// checkerboard pattern (that needs stride > 1); the output is max(tau, delta) frames long and
// its first delta are the prediction (all of them when delta >= tau). Nothing ties consecutive
// horizons together either: a per-horizon error that goes up and down comes from the weights or
// the batch-norm statistics a training run leaves, not from the layer pattern.
// BN: call eval() before predicting (LearnedPredictor does); train() uses batch statistics.
//
// Two paths compute the same function from the same parameters (fused(), FutureModel): the
// convolutions as matrix products on fvl's kernels in channels-last layout (conv_kernels.hpp,
// the default, in fp32 or bf16: precision()), or torch's own layers (the reference the tests
// hold the kernels to). The modules, and so the checkpoints, are the same either way.

#include "fvl/models/model.hpp"

namespace fvl {

class Conv1D : public FutureModel {
 public:
  explicit Conv1D(const ModelConfig& config);
  torch::Tensor forward(const WindowBatch& batch) override;
  const ModelConfig& config() const override { return config_; }

 private:
  // One Sequential of the layers above on [B, T, C] through the kernels.
  torch::Tensor run(torch::nn::Sequential& layers, torch::Tensor x);
  torch::Tensor forward_reference(const torch::Tensor& x, const torch::Tensor& o, const torch::Tensor& e);

  ModelConfig config_;
  torch::nn::Sequential enc_X{nullptr}, enc_O{nullptr}, enc_ego{nullptr}, inter{nullptr}, dec{nullptr};
  torch::nn::Conv1d out{nullptr};
};

}  // namespace fvl

// Conv1D (Yagi et al.): parameter count by layer, Yagi's released widths at hidden 128, shapes,
// delta < tau as their first delta frames, inputs it needs, eval-mode determinism, and that a
// checkpoint of the former layout (no 1x1 block) is refused naming the file.
#include <gtest/gtest.h>

#include <map>

#include "fvl/core/error.hpp"
#include "fvl/data/track.hpp"
#include "fvl/models/conv1d.hpp"
#include "fvl/kernels/conv_kernels.hpp"
#include "fvl/models/checkpoint_file.hpp"
#include "support/test_support.hpp"

using namespace fvl;

namespace {

int64_t parameter_count(torch::nn::Module& m) {
  int64_t n = 0;
  for (const auto& p : m.parameters()) n += p.numel();
  return n;
}

// Conv / deconv layer with kernel k and its batch norm (weight and bias).
int64_t layer(int64_t in, int64_t out, int64_t k) { return in * out * k + out + 2 * out; }

// Yagi et al.'s layers at width c (their 32, 64, 128, 128 | 256, 256 | 128, 64, 32, 32 at 128).
int64_t hand_count(int64_t c, int64_t k1) {
  const int64_t q = c / 4;
  auto stream = [&](int64_t in) { return layer(in, q, 3) + layer(q, 2 * q, 3) + layer(2 * q, 4 * q, 3) + layer(4 * q, 4 * q, 3); };
  const int64_t inter = layer(3 * c, 2 * c, 1) + layer(2 * c, 2 * c, 1);
  const int64_t dec = layer(2 * c, c, k1) + layer(c, 2 * q, 3) + layer(2 * q, q, 3) + layer(q, q, 3);
  const int64_t out = q * 4 + 4;  // 1x1 convolution, no batch norm
  return stream(4) + stream(50) + stream(3) + inter + dec + out;
}

WindowBatch batch(int64_t b, int tau, int delta) {
  WindowBatch w;
  w.image_size = torch::tensor({1242.f, 375.f}).repeat({b, 1});
  w.past_boxes = torch::rand({b, tau, 4}) * 300 + 5;
  w.past_flow = torch::randn({b, tau, 50});
  w.past_ego = torch::randn({b, tau, 3});
  w.planned_ego = torch::randn({b, delta, 3});
  return w;
}

using fvl::test::input_error;

// Conv1D as fvl built it before the 1x1 block: the same encoders, then the concatenation
// straight into ConvTranspose1d(3C, C, 3) BN ReLU, three more deconvolutions and a 1x1 output
// convolution, all in one Sequential "dec". Only its parameter names and shapes matter here.
class FormerConv1D : public FutureModel {
 public:
  explicit FormerConv1D(const ModelConfig& config) : config_(config) {
    const int c = config.hidden;
    auto conv = [](torch::nn::Sequential& s, int in, int out, bool transposed) {
      if (transposed)
        s->push_back(torch::nn::ConvTranspose1d(torch::nn::ConvTranspose1dOptions(in, out, 3)));
      else
        s->push_back(torch::nn::Conv1d(torch::nn::Conv1dOptions(in, out, 3)));
      s->push_back(torch::nn::BatchNorm1d(out));
      s->push_back(torch::nn::ReLU());
    };
    for (auto [name, in] : {std::pair{"enc_X", 4}, {"enc_O", kFlowDim}, {"enc_ego", 3}}) {
      torch::nn::Sequential s;
      conv(s, in, c / 4, false);
      conv(s, c / 4, c / 2, false);
      conv(s, c / 2, c, false);
      conv(s, c, c, false);
      register_module(name, s);
    }
    torch::nn::Sequential d;
    conv(d, 3 * c, c, true);
    conv(d, c, c / 2, true);
    conv(d, c / 2, c / 4, true);
    conv(d, c / 4, c / 4, true);
    d->push_back(torch::nn::Conv1d(torch::nn::Conv1dOptions(c / 4, 4, 1)));
    register_module("dec", d);
  }
  torch::Tensor forward(const WindowBatch&) override { throw std::logic_error("not used"); }
  const ModelConfig& config() const override { return config_; }

 private:
  ModelConfig config_;
};

}  // namespace

TEST(Conv1D, ParameterCountsByLayer) {
  for (int c : {8, 128, 512}) {
    Conv1D m(ModelConfig::from_cli_name("conv1d", c, 10, 10));
    EXPECT_EQ(parameter_count(m), hand_count(c, 3)) << c;
  }
  // The header's closed form 523 q^2 + 346 q + 4.
  EXPECT_EQ(parameter_count(*make_model(ModelConfig::from_cli_name("conv1d", 512, 10, 10))), 8613124);
  EXPECT_EQ(parameter_count(*make_model(ModelConfig::from_cli_name("conv1d", 128, 10, 10))), 546628);
  // delta > tau: the first deconvolution's kernel grows by delta - tau; delta < tau: as delta = tau.
  Conv1D longer(ModelConfig::from_cli_name("conv1d", 8, 10, 15));
  EXPECT_EQ(parameter_count(longer), hand_count(8, 8));
  Conv1D shorter(ModelConfig::from_cli_name("conv1d", 8, 10, 7));
  EXPECT_EQ(parameter_count(shorter), hand_count(8, 3));
}

TEST(Conv1D, Hidden128IsYagisReleasedConfiguration) {
  // takumayagi/fpl scripts/5fold.json: channel_list [32, 64, 128, 128], inter_list [256],
  // deconv_list [256, 128, 64, 32], kernel 3; the 1x1 block's input is the 3 streams' 128 each.
  Conv1D m(ModelConfig::from_cli_name("conv1d", 128, 10, 10));
  std::map<std::string, std::vector<int64_t>> shapes;
  for (const auto& p : m.named_parameters()) shapes[p.key()] = p.value().sizes().vec();
  using S = std::vector<int64_t>;
  for (const char* s : {"enc_X", "enc_O", "enc_ego"}) {
    const int64_t in = std::string(s) == "enc_X" ? 4 : std::string(s) == "enc_O" ? 50 : 3;
    EXPECT_EQ(shapes[std::string(s) + ".0.weight"], (S{32, in, 3})) << s;
    EXPECT_EQ(shapes[std::string(s) + ".3.weight"], (S{64, 32, 3})) << s;
    EXPECT_EQ(shapes[std::string(s) + ".6.weight"], (S{128, 64, 3})) << s;
    EXPECT_EQ(shapes[std::string(s) + ".9.weight"], (S{128, 128, 3})) << s;
    EXPECT_EQ(shapes[std::string(s) + ".10.weight"], (S{128})) << s;  // batch norm
  }
  EXPECT_EQ(shapes["inter.0.weight"], (S{256, 384, 1}));
  EXPECT_EQ(shapes["inter.1.weight"], (S{256}));
  EXPECT_EQ(shapes["inter.3.weight"], (S{256, 256, 1}));
  EXPECT_EQ(shapes["inter.4.weight"], (S{256}));
  // ConvTranspose1d weights are [in, out, k].
  EXPECT_EQ(shapes["dec.0.weight"], (S{256, 128, 3}));
  EXPECT_EQ(shapes["dec.3.weight"], (S{128, 64, 3}));
  EXPECT_EQ(shapes["dec.6.weight"], (S{64, 32, 3}));
  EXPECT_EQ(shapes["dec.9.weight"], (S{32, 32, 3}));
  EXPECT_EQ(shapes["dec.10.weight"], (S{32}));
  EXPECT_EQ(shapes["out.weight"], (S{4, 32, 1}));
  EXPECT_EQ(shapes["out.bias"], (S{4}));
  EXPECT_EQ(shapes.size(), 3u * 16 + 8 + 16 + 2);  // no other parameter
}

TEST(Conv1D, ShapesForSeveralHorizons) {
  torch::manual_seed(0);
  for (auto [tau, delta] : {std::pair{10, 10}, {9, 7}, {12, 20}, {10, 1}}) {
    Conv1D m(ModelConfig::from_cli_name("conv1d", 8, tau, delta));
    auto y = m.forward(batch(3, tau, delta));
    EXPECT_EQ(y.sizes(), (std::vector<int64_t>{3, delta, 4})) << tau << " " << delta;
  }
}

TEST(Conv1D, ShorterHorizonIsTheFirstFramesOfTau) {
  // As Yagi et al.: the network predicts tau frames and delta < tau keeps the first delta, so
  // the same weights give the same first frames.
  torch::manual_seed(4);
  Conv1D full(ModelConfig::from_cli_name("conv1d", 8, 10, 10));
  torch::manual_seed(4);
  Conv1D part(ModelConfig::from_cli_name("conv1d", 8, 10, 6));
  full.eval();
  part.eval();
  torch::NoGradGuard g;
  auto b = batch(5, 10, 10);
  auto y10 = full.forward(b);
  b.planned_ego = b.planned_ego.slice(1, 0, 6);
  auto y6 = part.forward(b);
  EXPECT_TRUE(torch::equal(y10.slice(1, 0, 6), y6));
}

TEST(Conv1D, NeedsFlowAndPastEgoAndEnoughFrames) {
  Conv1D m(ModelConfig::from_cli_name("conv1d", 8, 10, 10));
  auto b = batch(2, 10, 10);
  b.past_flow = torch::Tensor();
  try {
    m.forward(b);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()).rfind("Conv1D: the batch has no flow feature O (past_flow)", 0), 0u);
  }
  b = batch(2, 10, 10);
  b.past_ego = torch::Tensor();
  try {
    m.forward(b);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()).rfind("Conv1D: the batch has no past ego-motion (past_ego)", 0), 0u);
  }
  EXPECT_NE(input_error([] { Conv1D(ModelConfig::from_cli_name("conv1d", 8, 8, 10)); })
                .find("needs at least 9 past frames"),
            std::string::npos);
  EXPECT_NE(input_error([] { Conv1D(ModelConfig::from_cli_name("conv1d", 10, 10, 10)); })
                .find("must be a positive multiple of 4, got 10"),
            std::string::npos);
}

TEST(Conv1D, EvalModeIsPerWindow) {
  // In eval mode batch norm uses running statistics: a window's prediction does not depend on
  // the other windows of its batch.
  torch::manual_seed(2);
  Conv1D m(ModelConfig::from_cli_name("conv1d", 8, 10, 10));
  auto b = batch(4, 10, 10);
  m.forward(b);  // one training-mode pass updates the running statistics
  m.eval();
  torch::NoGradGuard g;
  auto all = m.forward(b);
  WindowBatch single;
  for (auto [dst, src] : {std::pair{&single.past_boxes, &b.past_boxes}, {&single.past_flow, &b.past_flow},
                          {&single.past_ego, &b.past_ego}, {&single.planned_ego, &b.planned_ego},
                          {&single.image_size, &b.image_size}})
    *dst = src->slice(0, 1, 2);
  auto one = m.forward(single);
  EXPECT_TRUE(torch::allclose(all.slice(0, 1, 2), one, 1e-5, 1e-6));
}

TEST(Conv1D, FormerLayoutCheckpointIsRefusedNamingTheFile) {
  // Same model configuration (conv1d hidden 8, 10 + 10 frames), so only the tensors tell the
  // layouts apart: loading must fail with the file's name, never load part of the weights.
  test::TempDir dir("fvl-conv1d");
  const ModelConfig config = ModelConfig::from_cli_name("conv1d", 8, 10, 10);
  FormerConv1D former(config);
  nlohmann::json header;
  header["kind"] = "model";
    const auto file = dir / "best.pt";
  write_checkpoint(file, header, former);
  const std::string msg = input_error([&] { load_model(file); });
  EXPECT_EQ(msg.rfind(file.string() + ": ", 0), 0u) << msg;
  EXPECT_NE(msg.find("checkpoint has 66 parameter, the model 74"), std::string::npos) << msg;
  EXPECT_NE(msg.find("'dec.0.weight' [24, 8, 3] in the checkpoint, 'inter.0.weight' [16, 24, 1] in the model"),
            std::string::npos)
      << msg;
  EXPECT_NE(msg.find("another layout of Conv1D"), std::string::npos) << msg;
}

// ---- The convolutions as matrix products (conv_kernels.hpp) -------------------------------------
namespace {

double max_rel(const torch::Tensor& a, const torch::Tensor& b) {
  return (a - b).abs().max().item<double>() / std::max(1e-30, b.abs().max().item<double>());
}

// conv::conv1d on [B, L, C] against torch's layer on [B, C, L], forward and every gradient.
void check_conv(torch::Dtype dtype, bool transposed, int64_t B, int64_t L, int64_t cin, int64_t cout, int64_t k,
                bool bias, kernels::Precision precision, double tol) {
  const auto opt = torch::TensorOptions().dtype(dtype);
  torch::Tensor x = torch::randn({B, L, cin}, opt).requires_grad_();
  torch::Tensor w = (torch::randn(transposed ? std::vector<int64_t>{cin, cout, k} : std::vector<int64_t>{cout, cin, k}, opt) * 0.2)
                        .requires_grad_();
  torch::Tensor b = bias ? torch::randn({cout}, opt).requires_grad_() : torch::Tensor();
  const torch::Tensor y = conv::conv1d(x, w, b, transposed, precision);
  const torch::Tensor xt = x.transpose(1, 2);
  const torch::Tensor ref = (transposed ? torch::conv_transpose1d(xt, w, b) : torch::conv1d(xt, w, b)).transpose(1, 2);
  const std::string what = std::string(transposed ? "transposed" : "conv") + " k " + std::to_string(k) + " cin " +
                           std::to_string(cin) + " cout " + std::to_string(cout) + " L " + std::to_string(L) +
                           (bias ? " bias" : "") + (precision == kernels::Precision::Bf16 ? " bf16" : "");
  ASSERT_EQ(y.sizes(), ref.sizes()) << what;
  EXPECT_LT(max_rel(y, ref), tol) << what;
  const torch::Tensor g = torch::randn(ref.sizes(), opt);
  std::vector<torch::Tensor> wrt{x, w};
  if (bias) wrt.push_back(b);
  const auto gy = torch::autograd::grad({(y * g).sum()}, wrt);
  const auto gr = torch::autograd::grad({(ref * g).sum()}, wrt);
  for (size_t i = 0; i < wrt.size(); ++i) EXPECT_LT(max_rel(gy[i], gr[i]), tol) << what << " gradient " << i << " (x w b)";
}

}  // namespace

TEST(ConvKernels, MatchTorchsLayersForwardAndBackward) {
  torch::manual_seed(31);
  for (bool transposed : {false, true})
    for (auto [L, cin, cout, k] : {std::tuple<int64_t, int64_t, int64_t, int64_t>{10, 4, 8, 3}, {6, 50, 33, 3},
                                   {2, 24, 16, 1}, {4, 7, 40, 4}, {3, 5, 3, 3}, {9, 70, 64, 3}})
      for (bool bias : {true, false}) {
        check_conv(torch::kDouble, transposed, 3, L, cin, cout, k, bias, kernels::Precision::Fp32, 1e-12);
        check_conv(torch::kFloat, transposed, 5, L, cin, cout, k, bias, kernels::Precision::Fp32, 2e-5);
        if (kernels::bf16_supported())
          check_conv(torch::kFloat, transposed, 5, L, cin, cout, k, bias, kernels::Precision::Bf16, 3e-2);
      }
}

TEST(ConvKernels, RefuseWhatTheyDoNotCompute) {
  const torch::Tensor x = torch::randn({2, 2, 4}), w = torch::randn({5, 4, 3});
  EXPECT_THROW(conv::conv1d(x, w, {}, false), c10::Error);                       // 2 frames, kernel 3
  EXPECT_THROW(conv::conv1d(torch::randn({2, 6, 3}), w, {}, false), c10::Error);  // 3 channels, the weight 4
  EXPECT_THROW(conv::conv1d(x.to(torch::kInt), w, {}, false), c10::Error);
}

// The whole model: the kernels against torch's layers, in training mode (batch statistics, the
// running statistics they update) and in eval mode, with every parameter's gradient.
TEST(Conv1D, FusedPathMatchesTorchsLayers) {
  for (auto [hidden, tau, delta] : {std::tuple{16, 10, 10}, {8, 9, 12}, {12, 12, 6}}) {
    torch::manual_seed(32);
    Conv1D fused(ModelConfig::from_cli_name("conv1d", hidden, tau, delta));
    torch::manual_seed(32);
    Conv1D reference(ModelConfig::from_cli_name("conv1d", hidden, tau, delta));
    reference.set_fused(false);
    const auto b = batch(6, tau, delta);
    const torch::Tensor yf = fused.forward(b), yr = reference.forward(b);
    ASSERT_EQ(yf.sizes(), yr.sizes());
    EXPECT_LT((yf - yr).abs().max().item<double>(), 2e-5) << hidden;
    const torch::Tensor w = torch::randn(yr.sizes());
    const auto pf = fused.parameters(), pr = reference.parameters();
    const auto gf = torch::autograd::grad({(yf * w).sum()}, pf), gr = torch::autograd::grad({(yr * w).sum()}, pr);
    const auto named = fused.named_parameters();
    // A convolution's bias before a batch norm in training mode has no gradient (the batch mean
    // takes it away): both are rounding noise there, next to the model's largest gradient.
    double largest = 0;
    for (const auto& g : gr) largest = std::max(largest, g.abs().max().item<double>());
    for (size_t i = 0; i < pf.size(); ++i) {
      const std::string& name = named[i].key();
      const auto dot = name.find('.');
      const bool before_bn = name.rfind(".bias") == name.size() - 5 && dot != std::string::npos && name.rfind("out.", 0) != 0 &&
                             std::stoi(name.substr(dot + 1)) % 3 == 0;
      if (before_bn) {
        EXPECT_LT(gf[i].abs().max().item<double>(), 1e-4 * largest) << hidden << " " << name;
        EXPECT_LT(gr[i].abs().max().item<double>(), 1e-4 * largest) << hidden << " " << name;
      } else {
        EXPECT_LT(max_rel(gf[i], gr[i]), 5e-4) << hidden << " " << name;
      }
    }
    const auto bf = fused.buffers(), br = reference.buffers();
    for (size_t i = 0; i < bf.size(); ++i) EXPECT_TRUE(torch::allclose(bf[i], br[i], 1e-5, 1e-6)) << "buffer " << i;
    fused.eval();
    reference.eval();
    torch::NoGradGuard g;
    EXPECT_LT((fused.forward(b) - reference.forward(b)).abs().max().item<double>(), 2e-5) << hidden;
    if (kernels::bf16_supported()) {
      fused.set_precision(kernels::Precision::Bf16);
      const torch::Tensor y16 = fused.forward(b), y32 = reference.forward(b);
      EXPECT_FALSE(torch::equal(y16, y32));
      EXPECT_LT(max_rel(y16, y32), 5e-2) << hidden;
    }
  }
}

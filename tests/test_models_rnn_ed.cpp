// RNN-ED: shapes and parameter counts per variant, missing inputs, the paper's equations checked
// by hand on the reference path, and a gradient check of the decoder's averaging.
#include <gtest/gtest.h>

#include "fvl/core/error.hpp"
#include "support/test_support.hpp"
#include "train_fixtures.hpp"
#include "fvl/models/inputs.hpp"
#include "fvl/models/rnn_ed.hpp"

using namespace fvl;

namespace {

using fvl::test::input_error;

int64_t parameter_count(torch::nn::Module& m) {
  int64_t n = 0;
  for (const auto& p : m.parameters()) n += p.numel();
  return n;
}

using test::random_batch;

std::shared_ptr<RnnEd> make(const std::string& v, int hidden, int tau = 4, int delta = 3) {
  return std::make_shared<RnnEd>(ModelConfig::from_cli_name(v, hidden, tau, delta));
}

}  // namespace

TEST(RnnEd, ParameterCountsMatchTheHandCountPerVariant) {
  // phi_X 5H, phi_O 51H, GRU 6H^2 + 6H, phi_H and phi_Y H^2 + H, phi_e 4H, phi_out 4H + 4.
  for (int64_t h : {3, 8, 512}) {
    const int64_t gru = 6 * h * h + 6 * h, lin = h * h + h, out = 4 * h + 4;
    const int64_t x = 5 * h + gru + lin + lin + gru + out;
    EXPECT_EQ(parameter_count(*make("x", h)), x) << h;
    EXPECT_EQ(parameter_count(*make("xe", h)), x + 4 * h) << h;
    EXPECT_EQ(parameter_count(*make("xo", h)), x + 51 * h + gru) << h;
    EXPECT_EQ(parameter_count(*make("xoe", h)), x + 51 * h + gru + 4 * h) << h;
  }
  // The header's closed forms at the paper's hidden size.
  EXPECT_EQ(parameter_count(*make("x", 512)), 3681796);
  EXPECT_EQ(parameter_count(*make("xe", 512)), 3683844);
  EXPECT_EQ(parameter_count(*make("xo", 512)), 5283844);
  EXPECT_EQ(parameter_count(*make("xoe", 512)), 5285892);
}

// The velocity input: [X_t, 100 (X_t - X_{t-1})], 0 at the window's first frame; phi_X reads 8
// values (4H more parameters); the configuration key is written only when it is not the paper's.
TEST(RnnEd, VelocityInputFeaturesParametersAndKey) {
  auto x = torch::tensor({{{0.5f, 0.5f, 0.1f, 0.1f}, {0.51f, 0.5f, 0.1f, 0.12f}, {0.51f, 0.5f, 0.1f, 0.12f}}});
  EXPECT_TRUE(torch::equal(model_inputs::box_features(x, BoxInput::Position), x));
  auto f = model_inputs::box_features(x, BoxInput::PositionVelocity);
  ASSERT_EQ(f.sizes(), (std::vector<int64_t>{1, 3, 8}));
  EXPECT_TRUE(torch::equal(f.narrow(2, 0, 4), x));
  EXPECT_TRUE(torch::allclose(f[0][0].narrow(0, 4, 4), torch::zeros({4})));  // nothing before the window
  EXPECT_TRUE(torch::allclose(f[0][1].narrow(0, 4, 4), torch::tensor({1.f, 0.f, 0.f, 2.f}), 1e-4, 1e-4));
  EXPECT_TRUE(torch::equal(f[0][2].narrow(0, 4, 4), torch::zeros({4})));  // standing still reads exactly 0
  // One frame at a time: dX where there is a frame before, 0 where not, whatever that row holds.
  auto before = torch::tensor({{0.5f, 0.5f, 0.1f, 0.1f}, {NAN, NAN, NAN, NAN}});
  auto now = torch::tensor({{0.51f, 0.5f, 0.1f, 0.12f}, {0.3f, 0.2f, 0.1f, 0.1f}});
  auto s = model_inputs::box_features_step(now, before, torch::tensor({true, false}));
  EXPECT_TRUE(torch::allclose(s[0], f[0][1]));
  EXPECT_TRUE(torch::equal(s[1], torch::cat({now[1], torch::zeros({4})})));
  EXPECT_EQ(model_inputs::box_feature_dim(BoxInput::Position), 4);
  EXPECT_EQ(model_inputs::box_feature_dim(BoxInput::PositionVelocity), 8);

  for (const char* v : {"x", "xoe", "cvae-x"}) {
    ModelConfig c = ModelConfig::from_cli_name(v, 8, 4, 3);
    EXPECT_FALSE(c.to_json().contains("box_input")) << v;
    const int64_t paper = parameter_count(*make_model(c));
    c.box_input = BoxInput::PositionVelocity;
    auto m = make_model(c);
    EXPECT_EQ(parameter_count(*m), paper + 4 * 8) << v;
    EXPECT_EQ(m->named_parameters()[std::string(v) == "cvae-x" ? "rnn_ed.phi_X.weight" : "phi_X.weight"].sizes(),
              (std::vector<int64_t>{8, 8})) << v;
    const auto j = c.to_json();
    EXPECT_EQ(j.at("box_input"), "position+velocity") << v;
    EXPECT_EQ(ModelConfig::from_json(j, "m.json").box_input, BoxInput::PositionVelocity) << v;
    auto y = m->forward(random_batch(3, 4, 3));
    EXPECT_EQ(y.sizes(), (std::vector<int64_t>{3, 3, 4})) << v;
    auto bad = j;
    bad["box_input"] = "speed";
    const std::string e = test::input_error([&] { ModelConfig::from_json(bad, "m.json"); });
    EXPECT_NE(e.find("m.json:box_input"), std::string::npos) << e;
    EXPECT_NE(e.find("expected position or position+velocity"), std::string::npos) << e;
    bad["box_input"] = 3;
    EXPECT_NE(test::input_error([&] { ModelConfig::from_json(bad, "m.json"); }).find("must be a string"), std::string::npos);
  }
  EXPECT_EQ(parse_box_input("Position+Velocity", "--box-input"), BoxInput::PositionVelocity);
  EXPECT_NE(test::input_error([&] { parse_box_input("velocity", "--box-input"); }).find("--box-input"), std::string::npos);
}

TEST(RnnEd, OutputShapeAndMakeModel) {
  torch::manual_seed(1);
  for (const char* v : {"x", "xe", "xo", "xoe"}) {
    auto m = make_model(ModelConfig::from_cli_name(v, 8, 5, 7));
    EXPECT_NE(std::dynamic_pointer_cast<RnnEd>(m), nullptr);
    auto b = random_batch(3, 5, 7);
    auto y = m->forward(b);
    EXPECT_EQ(y.sizes(), (std::vector<int64_t>{3, 7, 4})) << v;
    EXPECT_TRUE(y.requires_grad());
    EXPECT_EQ(m->config().display_name(), ModelConfig::from_cli_name(v, 8, 5, 7).display_name());
  }
}

TEST(RnnEd, MissingInputsAreInputErrorsNamingTheStream) {
  auto xo = make("xo", 8, 4, 3);
  auto no_flow = random_batch(2, 4, 3, false, true);
  EXPECT_EQ(input_error([&] { xo->forward(no_flow); }).rfind("RNN-ED-XO: the batch has no flow feature O (past_flow)", 0), 0u);
  auto xe = make("xe", 8, 4, 3);
  auto no_ego = random_batch(2, 4, 3, true, false);
  EXPECT_EQ(input_error([&] { xe->forward(no_ego); }).rfind("RNN-ED-XE: the batch has no planned ego-motion E (planned_ego)", 0), 0u);
  // Variants that do not read a stream accept batches without it.
  auto x = make("x", 8, 4, 3);
  EXPECT_NO_THROW(x->forward(random_batch(2, 4, 3, false, false)));
  auto wrong_tau = random_batch(2, 6, 3);
  EXPECT_EQ(input_error([&] { x->forward(wrong_tau); }), "RNN-ED-X: past_boxes has shape [2, 6, 4], expected [2, 4, 4]");
  auto xoe = make("xoe", 8, 4, 3);
  auto short_ego = random_batch(2, 4, 3);
  short_ego.planned_ego = torch::zeros({2, 2, 3});
  EXPECT_EQ(input_error([&] { xoe->forward(short_ego); }), "RNN-ED-XOE: planned_ego has shape [2, 2, 3], expected [2, 3, 3]");
}

TEST(RnnEd, NormalisationScales) {
  auto size = torch::tensor({{200.f, 100.f}});
  auto boxes = torch::tensor({{{100.f, 50.f, 20.f, 10.f}}});
  EXPECT_TRUE(torch::allclose(model_inputs::normalise_boxes(boxes, size), torch::tensor({{{0.5f, 0.5f, 0.1f, 0.1f}}})));
  auto flow = torch::zeros({1, 1, 50});
  flow[0][0][0] = 2;   // u of the first cell: 2 px of 200 = 1 %
  flow[0][0][49] = 3;  // v of the last cell: 3 px of 100 = 3 %
  auto o = model_inputs::normalise_flow(flow, size);
  EXPECT_FLOAT_EQ(o[0][0][0].item<float>(), 1.f);
  EXPECT_FLOAT_EQ(o[0][0][49].item<float>(), 3.f);
  auto e = model_inputs::normalise_ego(torch::tensor({{{0.3f, 15.f, -2.f}}}));
  EXPECT_TRUE(torch::allclose(e, torch::tensor({{{0.3f, 1.5f, -0.2f}}})));
}

// The paper's equations by hand at hidden 2, with every weight set: X-only encoder of one step
// and a one-step decoder with ego-motion, against a hand evaluation of the GRU.
TEST(RnnEd, EquationsByHandOnTheReferencePath) {
  auto m = make("xoe", 2, 1, 1);
  torch::NoGradGuard g;
  for (auto& p : m->parameters()) p.fill_(0);
  // phi_X: (ReLU of) x[0] into unit 0 and x[1] into unit 1; phi_O: o[0] into unit 0.
  m->phi_X->weight.copy_(torch::tensor({{1.f, 0.f, 0.f, 0.f}, {0.f, 1.f, 0.f, 0.f}}));
  m->phi_O->weight[0][0] = 1;
  // All GRUs: candidate n = tanh(W_in x), gates at s(0) = 1/2 -> h' = (tanh(x) + h) / 2.
  for (auto* gru : {&m->gru_X, &m->gru_O, &m->gru_Y})
    (*gru)->weight_ih.slice(0, 4, 6).copy_(torch::eye(2));
  m->phi_H->weight.copy_(torch::eye(2));
  m->phi_Y->weight.copy_(torch::eye(2) * 2);
  m->phi_e->weight.copy_(torch::tensor({{1.f, 0.f, 0.f}, {0.f, 0.f, 0.f}}));
  m->phi_out->weight.copy_(torch::tensor({{1.f, 0.f}, {0.f, 1.f}, {1.f, 1.f}, {0.f, 0.f}}));

  auto x = torch::tensor({{{0.4f, 0.2f, 0.f, 0.f}}});
  auto o = torch::zeros({1, 1, 50});
  o[0][0][0] = 0.6f;
  auto e = torch::tensor({{{0.5f, 0.f, 0.f}}});
  const double hx0 = std::tanh(0.4) / 2, hx1 = std::tanh(0.2) / 2;  // from h = 0
  const double ho0 = std::tanh(0.6) / 2, ho1 = 0;
  const double H0 = (hx0 + ho0) / 2, H1 = (hx1 + ho1) / 2;  // phi_H = ReLU(identity)
  auto H = m->encode(x, o);
  EXPECT_NEAR(H[0][0].item<double>(), H0, 1e-6);
  EXPECT_NEAR(H[0][1].item<double>(), H1, 1e-6);
  // f = Average(phi_Y(H), phi_e(E)) = ((2 H0 + 0.5) / 2, (2 H1 + 0) / 2)
  const double f0 = (2 * H0 + 0.5) / 2, f1 = H1;
  const double y0 = (std::tanh(f0) + H0) / 2, y1 = (std::tanh(f1) + H1) / 2;
  auto out = m->decode(H, e);
  EXPECT_NEAR(out[0][0][0].item<double>(), y0, 1e-6);
  EXPECT_NEAR(out[0][0][1].item<double>(), y1, 1e-6);
  EXPECT_NEAR(out[0][0][2].item<double>(), y0 + y1, 1e-6);
  EXPECT_NEAR(out[0][0][3].item<double>(), 0, 1e-6);
  // RNN-ED is deterministic: its K futures are K copies of the one.
  torch::Generator gen = make_generator(1);
  const auto futures = m->decode_samples(H, e, 3, gen);
  ASSERT_EQ(futures.size(0), 3);
  for (int k = 0; k < 3; ++k) EXPECT_TRUE(torch::equal(futures[k], out));
}

// The Keras architecture by hand, same layout: ReLU candidates (n = ReLU(W_in x), so a negative
// pre-activation gives 0 where tanh gives a negative value), the first decoder input zero in
// place of phi_Y(H) (phi_Y's weights do not matter to step 1), and tanh on the output; on the
// fused and the reference path.
TEST(RnnEd, KerasArchitectureByHand) {
  auto config = ModelConfig::from_cli_name("xoe", 2, 1, 1);
  config.arch = RnnEdArch::Keras;
  auto m = std::make_shared<RnnEd>(config);
  torch::NoGradGuard g;
  for (auto& p : m->parameters()) p.fill_(0);
  m->phi_X->weight.copy_(torch::tensor({{1.f, 0.f, 0.f, 0.f}, {0.f, 1.f, 0.f, 0.f}}));
  m->phi_O->weight[0][0] = 1;
  for (auto* gru : {&m->gru_X, &m->gru_O}) (*gru)->weight_ih.slice(0, 4, 6).copy_(torch::eye(2));
  m->gru_Y->weight_ih.slice(0, 4, 6).copy_(torch::tensor({{1.f, 0.f}, {0.f, -1.f}}));
  m->phi_H->weight.copy_(torch::eye(2));
  m->phi_Y->weight.copy_(torch::eye(2) * 7);  // unused at the first decoder step
  m->phi_e->weight.copy_(torch::tensor({{1.f, 0.f, 0.f}, {1.f, 0.f, 0.f}}));
  m->phi_out->weight.copy_(torch::tensor({{1.f, 0.f}, {0.f, 1.f}, {1.f, 1.f}, {0.f, 0.f}}));

  auto x = torch::tensor({{{0.4f, 0.2f, 0.f, 0.f}}});
  auto o = torch::zeros({1, 1, 50});
  o[0][0][0] = 0.6f;
  auto e = torch::tensor({{{0.5f, 0.f, 0.f}}});
  // Gates at s(0) = 1/2: h' = (n + h) / 2 with n = ReLU(W_in x).
  const double H0 = (0.4 / 2 + 0.6 / 2) / 2, H1 = (0.2 / 2 + 0) / 2;
  // f = Average(0, phi_e(E)) = (0.25, 0.25); gru_Y: n = ReLU(0.25, -0.25) = (0.25, 0).
  const double y0 = (0.25 + H0) / 2, y1 = (0 + H1) / 2;
  for (bool fused : {true, false}) {
    m->set_fused(fused);
    auto H = m->encode(x, o);
    EXPECT_NEAR(H[0][0].item<double>(), H0, 1e-6) << fused;
    EXPECT_NEAR(H[0][1].item<double>(), H1, 1e-6) << fused;
    auto out = m->decode(H, e);
    EXPECT_NEAR(out[0][0][0].item<double>(), std::tanh(y0), 1e-6) << fused;
    EXPECT_NEAR(out[0][0][1].item<double>(), std::tanh(y1), 1e-6) << fused;
    EXPECT_NEAR(out[0][0][2].item<double>(), std::tanh(y0 + y1), 1e-6) << fused;
    EXPECT_NEAR(out[0][0][3].item<double>(), 0, 1e-6) << fused;
  }
  // The output layer bounds the offsets to (-1, 1) normalised image units.
  m->phi_out->bias.fill_(50);
  EXPECT_LE(m->decode(m->encode(x, o), e).max().item<double>(), 1.0);
}

// Gradient check of the decoder's input averaging f = Average(phi_Y(h), phi_e(E)): autograd
// against central differences in double precision, with respect to E and to H.
TEST(RnnEd, DecoderAveragingGradientCheck) {
  torch::manual_seed(3);
  auto m = make("xe", 5, 2, 3);
  m->to(torch::kDouble);
  auto H = torch::rand({2, 5}, torch::kDouble).requires_grad_();
  auto e = torch::randn({2, 3, 3}, torch::kDouble).requires_grad_();
  auto w = torch::randn({2, 3, 4}, torch::kDouble);
  auto loss = [&](const torch::Tensor& HH, const torch::Tensor& ee) { return (m->decode(HH, ee) * w).sum(); };
  auto grads = torch::autograd::grad({loss(H, e)}, {H, e});
  torch::NoGradGuard g;
  const double eps = 1e-6;
  for (int which = 0; which < 2; ++which) {
    auto base = (which == 0 ? H : e).detach();
    auto flat = base.reshape(-1);
    for (int64_t k = 0; k < flat.numel(); ++k) {
      auto plus = flat.clone(), minus = flat.clone();
      plus[k] += eps;
      minus[k] -= eps;
      auto p = plus.view(base.sizes()), q = minus.view(base.sizes());
      double num = which == 0 ? (loss(p, e) - loss(q, e)).item<double>() : (loss(H, p) - loss(H, q)).item<double>();
      num /= 2 * eps;
      EXPECT_NEAR(grads[which].reshape(-1)[k].item<double>(), num, 1e-7) << which << " " << k;
    }
  }
  // And the first decoder step is the explicit average f = (phi_Y(H) + phi_e(E_1)) / 2.
  torch::GradMode::set_enabled(true);
  auto a = torch::relu(m->phi_Y(H)), b = torch::relu(m->phi_e(e.select(1, 0)));
  auto f = (a + b) * 0.5;
  auto h1 = m->gru_Y(f, H);
  auto direct = m->phi_out(h1);
  auto via_decode = m->decode(H, e).select(1, 0);
  EXPECT_TRUE(torch::allclose(direct, via_decode, 1e-12, 1e-12));
}

// Conv1D (Yagi et al.): parameter count by layer, shapes, inputs it needs, eval-mode determinism.
#include <gtest/gtest.h>

#include "fvl/core/error.hpp"
#include "fvl/models/conv1d.hpp"

using namespace fvl;

namespace {

int64_t parameter_count(torch::nn::Module& m) {
  int64_t n = 0;
  for (const auto& p : m.parameters()) n += p.numel();
  return n;
}

// Conv / deconv layer with kernel k and its batch norm.
int64_t layer(int64_t in, int64_t out, int64_t k) { return in * out * k + out + 2 * out; }

int64_t hand_count(int64_t c, int64_t k1) {
  const int64_t q = c / 4;
  auto stream = [&](int64_t in) { return layer(in, q, 3) + layer(q, 2 * q, 3) + layer(2 * q, 4 * q, 3) + layer(4 * q, 4 * q, 3); };
  const int64_t dec = layer(3 * c, c, k1) + layer(c, 2 * q, 3) + layer(2 * q, q, 3) + layer(q, q, 3) + (q * 4 + 4);
  return stream(4) + stream(50) + stream(3) + dec;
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

}  // namespace

TEST(Conv1D, ParameterCountsByLayer) {
  for (int c : {8, 128, 512}) {
    Conv1D m(ModelConfig::from_cli_name("conv1d", c, 10, 10));
    EXPECT_EQ(parameter_count(m), hand_count(c, 3)) << c;
  }
  // The header's closed form 411 q^2 + 298 q + 4.
  EXPECT_EQ(parameter_count(*make_model(ModelConfig::from_cli_name("conv1d", 512, 10, 10))), 6771972);
  EXPECT_EQ(parameter_count(*make_model(ModelConfig::from_cli_name("conv1d", 128, 10, 10))), 430404);
  // delta != tau: the first deconvolution's kernel absorbs the difference.
  Conv1D longer(ModelConfig::from_cli_name("conv1d", 8, 10, 15));
  EXPECT_EQ(parameter_count(longer), hand_count(8, 8));
}

TEST(Conv1D, ShapesForSeveralHorizons) {
  torch::manual_seed(0);
  for (auto [tau, delta] : {std::pair{10, 10}, {9, 7}, {12, 20}}) {
    Conv1D m(ModelConfig::from_cli_name("conv1d", 8, tau, delta));
    auto y = m.forward(batch(3, tau, delta));
    EXPECT_EQ(y.sizes(), (std::vector<int64_t>{3, delta, 4})) << tau << " " << delta;
  }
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
  EXPECT_THROW(Conv1D(ModelConfig::from_cli_name("conv1d", 8, 8, 10)), InputError);
  EXPECT_THROW(Conv1D(ModelConfig::from_cli_name("conv1d", 8, 10, 7)), InputError);
  EXPECT_THROW(Conv1D(ModelConfig::from_cli_name("conv1d", 10, 10, 10)), InputError);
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

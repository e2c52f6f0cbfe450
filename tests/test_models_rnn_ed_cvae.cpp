// CVAE-X / -XOE (models/rnn_ed_cvae.hpp): registered by its names with its own keys, shapes of a
// forward pass and of K samples, samples seeded and different, forward() at the prior mean, KL by
// hand, causality (the true future is read only by training_loss), the training loss going down
// on a tiny set, and a checkpoint round trip.
#include <gtest/gtest.h>

#include <cmath>

#include "fvl/core/error.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/kernels/gemm.hpp"
#include "fvl/models/checkpoint.hpp"
#include "fvl/models/checkpoint_file.hpp"
#include "fvl/models/registry.hpp"
#include "fvl/models/rnn_ed_cvae.hpp"
#include "fvl/train/run.hpp"
#include "fvl/train/trainer.hpp"
#include "support/test_support.hpp"
#include "train_fixtures.hpp"

using namespace fvl;

namespace {

using test::input_error;

using test::random_batch;

ModelConfig cvae_config(const std::string& name, int hidden = 16, int tau = 4, int delta = 3) {
  ModelConfig c = ModelConfig::from_cli_name(name, hidden, tau, delta);
  c.cvae.latent = 8;
  return c;
}

std::shared_ptr<RnnEdCvae> make_cvae(const std::string& name, int hidden = 16, int tau = 4, int delta = 3) {
  torch::manual_seed(2);
  return std::make_shared<RnnEdCvae>(cvae_config(name, hidden, tau, delta));
}

}  // namespace

TEST(RnnEdCvae, RegisteredByItsNamesWithItsOwnKeys) {
  const auto m = find_model("cvae-xoe");
  ASSERT_TRUE(m.has_value());
  EXPECT_EQ(m->family->role(), ModelRole::Learned);
  EXPECT_EQ(m->family->kind(), "rnn_ed_cvae");
  EXPECT_EQ(m->display(), "CVAE-XOE");
  EXPECT_EQ(find_model("CVAE-X")->cli(), "cvae-x");
  const ModelConfig d = ModelConfig::defaults("cvae-x");
  EXPECT_EQ(d.hidden, 512);
  EXPECT_EQ(d.cvae.latent, 32);
  EXPECT_FALSE(d.reads_flow());
  EXPECT_TRUE(ModelConfig::defaults("cvae-xoe").reads_planned_ego());
  ModelConfig c = cvae_config("cvae-xo");
  c.cvae.kl_weight = 0.25;
  c.cvae.train_samples = 3;
  const auto j = c.to_json();
  EXPECT_EQ(j.at("kind"), "rnn_ed_cvae");
  EXPECT_EQ(j.at("variant"), "xo");
  EXPECT_EQ(j.at("latent"), 8);
  const ModelConfig back = ModelConfig::from_json(j, "config.json:model");
  EXPECT_EQ(back.cli_name(), "cvae-xo");
  EXPECT_EQ(back.cvae.latent, 8);
  EXPECT_EQ(back.cvae.kl_weight, 0.25);
  EXPECT_EQ(back.cvae.train_samples, 3);
  auto bad = j;
  bad["latent"] = 0;
  EXPECT_NE(input_error([&] { ModelConfig::from_json(bad, "c.json:model"); }).find("c.json:model:latent"), std::string::npos);
  bad = j;
  bad.erase("kl_weight");
  EXPECT_NE(input_error([&] { ModelConfig::from_json(bad, "c.json:model"); }).find("c.json:model:kl_weight"), std::string::npos);
  EXPECT_TRUE(make_model(c)->stochastic());
  EXPECT_FALSE(make_model(ModelConfig::from_cli_name("x", 8, 4, 3))->stochastic());
}

TEST(RnnEdCvae, ShapesOfAForwardPassAndOfKSamples) {
  for (const char* name : {"cvae-x", "cvae-xoe"}) {
    auto model = make_cvae(name);
    const auto b = random_batch(5, 4, 3, true, true);
    EXPECT_EQ(model->forward(b).sizes(), (std::vector<int64_t>{5, 3, 4})) << name;
    torch::Generator g = make_generator(1);
    EXPECT_EQ(model->sample(b, 7, g).sizes(), (std::vector<int64_t>{7, 5, 3, 4})) << name;
    LearnedPredictor p(model);
    EXPECT_TRUE(p.stochastic());
    torch::Generator g2 = make_generator(1);
    const auto boxes = p.predict_samples(b, 3, 6, g2);
    EXPECT_EQ(boxes.sizes(), (std::vector<int64_t>{6, 5, 3, 4}));
  }
  // Missing inputs name the model and the stream, as RNN-ED's do.
  auto xoe = make_cvae("cvae-xoe");
  const auto no_flow = random_batch(2, 4, 3, false, true);
  torch::Generator g = make_generator(1);
  EXPECT_NE(input_error([&] { xoe->sample(no_flow, 2, g); }).find("CVAE-XOE"), std::string::npos);
}

TEST(RnnEdCvae, SamplesAreSeededAndDifferFromEachOther) {
  auto model = make_cvae("cvae-xoe");
  const auto b = random_batch(4, 4, 3);
  torch::NoGradGuard no_grad;
  torch::Generator g1 = make_generator(42), g2 = make_generator(42), g3 = make_generator(43);
  const auto a = model->sample(b, 10, g1), same = model->sample(b, 10, g2), other = model->sample(b, 10, g3);
  EXPECT_TRUE(torch::equal(a, same));
  EXPECT_GT((a - other).abs().max().item<double>(), 1e-6);
  // The K futures of one window are not copies of one another.
  EXPECT_GT(a.std(0).mean().item<double>(), 1e-6);
  // The global torch seed does not enter: only the caller's generator.
  torch::manual_seed(123);
  torch::Generator g4 = make_generator(42);
  EXPECT_TRUE(torch::equal(model->sample(b, 10, g4), a));
}

// set_precision reaches RNN-ED's encoders and decoder: bf16 samples of the same generator state
// are the fp32 ones up to bf16's rounding (and equal where the CPU has no AVX512-BF16).
TEST(RnnEdCvae, PrecisionReachesTheSharedEncodersAndDecoder) {
  auto model = make_cvae("cvae-xoe", 32);
  const auto b = random_batch(5, 4, 3);
  torch::NoGradGuard no_grad;
  torch::Generator g1 = make_generator(7), g2 = make_generator(7);
  const auto fp32 = model->sample(b, 6, g1);
  model->set_precision(kernels::Precision::Bf16);
  EXPECT_EQ(model->rnn_ed->precision(), kernels::Precision::Bf16);
  const auto bf16 = model->sample(b, 6, g2);
  const double diff = (bf16 - fp32).abs().max().item<double>(), scale = fp32.abs().max().item<double>();
  if (kernels::effective(kernels::Precision::Bf16) == kernels::Precision::Bf16) {
    EXPECT_GT(diff, 0);
    EXPECT_LT(diff, 0.05 * scale);
  } else {
    EXPECT_EQ(diff, 0);
  }
  model->set_precision(kernels::Precision::Fp32);
  torch::Generator g3 = make_generator(7);
  EXPECT_TRUE(torch::equal(model->sample(b, 6, g3), fp32));
}

TEST(RnnEdCvae, ForwardIsTheDecoderAtThePriorMean) {
  auto model = make_cvae("cvae-x");
  const auto b = random_batch(3, 4, 3, false, false);
  torch::NoGradGuard no_grad;
  // A prior of (near) zero variance: every sample is the prior mean, i.e. forward().
  auto& last = *model->prior_net->ptr<torch::nn::LinearImpl>(2);
  last.weight.narrow(0, 8, 8).zero_();
  last.bias.narrow(0, 8, 8).fill_(-30.0);  // log variance, clamped at -12: sigma 0.0025
  torch::Generator g = make_generator(3);
  const auto s = model->sample(b, 5, g);
  const auto f = model->forward(b);
  EXPECT_LT((s - f.unsqueeze(0)).abs().max().item<double>(), 1e-3);
}

TEST(RnnEdCvae, KlDivergenceByHand) {
  // KL(N(1, 1) || N(0, 1)) = 1/2 per dimension; KL(N(0, e^-2) || N(0, 1)) = 1/2 (0 + 2 + e^-2 - 1).
  const RnnEdCvae::Gaussian p{torch::zeros({1, 2}), torch::zeros({1, 2})};
  const RnnEdCvae::Gaussian q{torch::tensor({{1.f, 0.f}}), torch::tensor({{0.f, -2.f}})};
  EXPECT_NEAR(RnnEdCvae::kl_divergence(q, p).item<double>(), 0.5 + 0.5 * (1 + std::exp(-2.0)), 1e-6);
  EXPECT_NEAR(RnnEdCvae::kl_divergence(p, p).item<double>(), 0.0, 1e-9);
}

TEST(RnnEdCvae, OnlyTheTrainingLossReadsTheTrueFuture) {
  auto model = make_cvae("cvae-xoe");
  auto b = random_batch(4, 4, 3);
  torch::NoGradGuard no_grad;
  torch::Generator g1 = make_generator(5), g2 = make_generator(5);
  const auto before = model->sample(b, 4, g1);
  const auto forward_before = model->forward(b);
  b.future_boxes = b.future_boxes * 3 + 50;
  EXPECT_TRUE(torch::equal(model->sample(b, 4, g2), before));
  EXPECT_TRUE(torch::equal(model->forward(b), forward_before));
  // The training loss does read it (through the recognition net).
  torch::manual_seed(9);
  const auto l1 = objective(model->training_loss(b, target_offsets(b), Loss::Euclidean)).item<double>();
  b.future_boxes = b.future_boxes + 40;
  torch::manual_seed(9);
  const auto l2 = objective(model->training_loss(b, target_offsets(b), Loss::Euclidean)).item<double>();
  EXPECT_NE(l1, l2);
  EXPECT_NE(input_error([&] { model->training_loss(b, target_offsets(b), Loss::Rmse); }).find("`loss=rmse`"),
            std::string::npos);
}

TEST(RnnEdCvae, TrainingLossGoesDownOnATinySet) {
  TrainDataOptions d;
  d.spec = WindowSpec{4, 3, 2};
  d.val_fraction = 0.25;
  const TrainingData data = prepare_training_data(test::generated_tracks(8, 4, 30), d, 5, "gen");
  torch::manual_seed(1);
  ModelConfig c = cvae_config("cvae-x", 16, 4, 3);
  c.cvae.kl_weight = 1e-3;
  auto model = make_model(c);
  TrainOptions o;
  o.epochs = 10;
  o.batch = 16;
  o.lr = 0.005;
  Trainer trainer(model, o, data.train, data.val);
  torch::manual_seed(7);
  const double before = objective(model->training_loss(data.train, target_offsets(data.train), Loss::Euclidean)).item<double>();
  while (!trainer.finished()) trainer.run_epoch();
  torch::manual_seed(7);
  const double after = objective(model->training_loss(data.train, target_offsets(data.train), Loss::Euclidean)).item<double>();
  EXPECT_LT(after, 0.5 * before);
  const auto& h = trainer.history();
  EXPECT_LT(h.back().train_rmse, 0.5 * h.front().train_rmse);
  EXPECT_LT(trainer.best()->val_rmse, h.front().val_rmse);
}

TEST(RnnEdCvae, CheckpointRoundTripKeepsTheModelAndItsKeys) {
  test::TempDir dir("cvae-ckpt");
  ModelConfig c = cvae_config("cvae-xoe");
  c.cvae.kl_weight = 0.01;
  torch::manual_seed(4);
  auto model = make_model(c);
  write_checkpoint(dir / "best.pt", {{"kind", "model"}}, *model);
  const auto loaded = load_predictor(dir / "best.pt", "cvae-xoe");
  EXPECT_EQ(loaded->name(), "CVAE-XOE");
  ASSERT_TRUE(loaded->stochastic());
  const auto* learned = dynamic_cast<const LearnedPredictor*>(loaded.get());
  ASSERT_NE(learned, nullptr);
  EXPECT_EQ(learned->model()->config().cvae.kl_weight, 0.01);
  EXPECT_EQ(test::max_param_difference(*model, *learned->model()), 0.0);
  const auto b = random_batch(3, 4, 3);
  torch::NoGradGuard no_grad;
  model->eval();
  torch::Generator g1 = make_generator(8), g2 = make_generator(8);
  EXPECT_TRUE(torch::allclose(LearnedPredictor(model).predict_samples(b, 3, 5, g1), loaded->predict_samples(b, 3, 5, g2)));
  // Another model's name is refused, naming both.
  EXPECT_NE(input_error([&] { load_predictor(dir / "best.pt", "xoe"); }).find("CVAE-XOE"), std::string::npos);
}

// The spread scales every sample's offsets about the best guess; 1 leaves the draws as they were.
TEST(RnnEdCvae, SpreadScalesTheFuturesAboutTheBestGuess) {
  auto model = make_cvae("cvae-xoe");
  const auto b = random_batch(4, 4, 3);
  torch::NoGradGuard no_grad;
  model->eval();
  torch::Generator g1 = make_generator(5), g2 = make_generator(5), g3 = make_generator(5);
  const auto drawn = model->sample(b, 6, g1);
  model->set_spread(1);
  EXPECT_TRUE(torch::equal(model->sample(b, 6, g2), drawn));
  model->set_spread(2.5);
  EXPECT_EQ(model->config().cvae.spread, 2.5);
  const auto best = model->forward(b).unsqueeze(0);
  const auto wide = model->sample(b, 6, g3);
  EXPECT_TRUE(torch::allclose(wide - best, 2.5 * (drawn - best), 1e-5, 1e-6));
  EXPECT_GT((wide - drawn).abs().max().item<double>(), 1e-6);
  EXPECT_THROW(model->set_spread(0), std::invalid_argument);
  EXPECT_THROW(model->set_spread(std::nan("")), std::invalid_argument);
  // A model that does not sample has no spread.
  torch::manual_seed(1);
  auto x = make_model(ModelConfig::from_cli_name("x", 8, 4, 3));
  EXPECT_THROW(x->set_spread(2), std::logic_error);
}

// "spread" is in the model's keys only when it is not 1 (files of before it read as 1); a bad
// one is refused naming the key.
TEST(RnnEdCvae, SpreadIsAKeyOnlyWhenSet) {
  ModelConfig c = cvae_config("cvae-x");
  EXPECT_FALSE(c.to_json().contains("spread"));
  c.cvae.spread = 1.75;
  const auto j = c.to_json();
  ASSERT_TRUE(j.contains("spread"));
  EXPECT_EQ(ModelConfig::from_json(j, "m").cvae.spread, 1.75);
  auto bad = j;
  bad["spread"] = -1;
  EXPECT_NE(input_error([&] { ModelConfig::from_json(bad, "m"); }).find("spread"), std::string::npos);
  bad["spread"] = "wide";
  EXPECT_NE(input_error([&] { ModelConfig::from_json(bad, "m"); }).find("spread"), std::string::npos);
  auto absent = j;
  absent.erase("spread");
  EXPECT_EQ(ModelConfig::from_json(absent, "m").cvae.spread, 1.0);
}

// The model registry, ModelConfig names and JSON, make_model, the training target and its inverse, LearnedPredictor.
#include <gtest/gtest.h>

#include "fvl/core/error.hpp"
#include "support/test_support.hpp"
#include "fvl/models/model.hpp"
#include "fvl/models/registry.hpp"

using namespace fvl;

namespace {

using fvl::test::input_error;

WindowBatch two_windows() {
  WindowBatch b;
  b.past_boxes = torch::zeros({2, 3, 4});
  b.past_boxes.select(1, 2).copy_(torch::tensor({{100.f, 50.f, 20.f, 10.f}, {10.f, 20.f, 4.f, 8.f}}));
  b.future_boxes = torch::zeros({2, 2, 4});
  b.future_boxes.select(0, 0).copy_(torch::tensor({{110.f, 50.f, 20.f, 10.f}, {120.f, 60.f, 40.f, 10.f}}));
  b.future_boxes.select(0, 1).copy_(torch::tensor({{10.f, 20.f, 4.f, 8.f}, {0.f, 0.f, 0.f, 0.f}}));
  b.image_size = torch::tensor({{200.f, 100.f}, {40.f, 80.f}});
  return b;
}

}  // namespace

TEST(ModelConfig, NamesOfAllLearnedRows) {
  EXPECT_EQ(ModelConfig::from_cli_name("x", 8, 10, 10).display_name(), "RNN-ED-X");
  EXPECT_EQ(ModelConfig::from_cli_name("XE", 8, 10, 10).display_name(), "RNN-ED-XE");
  EXPECT_EQ(ModelConfig::from_cli_name("xo", 8, 10, 10).display_name(), "RNN-ED-XO");
  EXPECT_EQ(ModelConfig::from_cli_name("RNN-ED-XOE", 8, 10, 10).display_name(), "RNN-ED-XOE");
  auto c = ModelConfig::from_cli_name("Conv1D", 8, 10, 10);
  EXPECT_EQ(c.kind, "conv1d");
  EXPECT_EQ(c.display_name(), "Conv1D");
  EXPECT_EQ(c.cli_name(), "conv1d");
  EXPECT_EQ(ModelConfig::from_cli_name("xoe", 8, 10, 10).cli_name(), "xoe");
  EXPECT_EQ(parse_variant("XoE"), Variant::XOE);
  EXPECT_EQ(to_string(Variant::XO), "xo");
  EXPECT_TRUE(uses_flow(Variant::XO));
  EXPECT_FALSE(uses_flow(Variant::XE));
  EXPECT_TRUE(uses_ego(Variant::XE));
  EXPECT_FALSE(uses_ego(Variant::X));
}

TEST(ModelConfig, BadNamesAndSizesSayWhat) {
  EXPECT_EQ(input_error([] { ModelConfig::from_cli_name("lstm", 8, 10, 10); }),
            "`model`: unknown model 'lstm'; expected conv1d, x, xe, xo, xoe, cvae-x, cvae-xe, cvae-xo or cvae-xoe");
  EXPECT_EQ(input_error([] { parse_variant("xy"); }),
            "variant: unknown RNN-ED variant 'xy'; expected x, xe, xo or xoe");
  EXPECT_NE(input_error([] { ModelConfig::from_cli_name("x", 0, 10, 10); }).find("hidden size must be positive"),
            std::string::npos);
}

TEST(ModelConfig, JsonRoundTripAndErrorsNameTheKey) {
  auto c = ModelConfig::from_cli_name("xo", 16, 8, 6);
  auto j = c.to_json();
  EXPECT_EQ(j.dump(), R"({"future":6,"hidden":16,"kind":"rnn_ed","past":8,"variant":"xo"})");
  auto d = ModelConfig::from_json(j, "ckpt/model.json");
  EXPECT_EQ(d.kind, "rnn_ed");
  EXPECT_EQ(d.variant, Variant::XO);
  EXPECT_EQ(d.hidden, 16);
  EXPECT_EQ(d.past, 8);
  EXPECT_EQ(d.future, 6);
  auto keras = c;
  keras.arch = RnnEdArch::Keras;
  EXPECT_EQ(keras.to_json().dump(), R"({"arch":"keras","future":6,"hidden":16,"kind":"rnn_ed","past":8,"variant":"xo"})");
  EXPECT_EQ(ModelConfig::from_json(keras.to_json(), "m").arch, RnnEdArch::Keras);
  EXPECT_EQ(d.arch, RnnEdArch::Fvl);  // no "arch": the checkpoints written before it
  auto conv = ModelConfig::from_json(ModelConfig::from_cli_name("conv1d", 8, 10, 10).to_json(), "m");
  EXPECT_EQ(conv.kind, "conv1d");

  auto bad = j;
  bad["variant"] = "xq";
  EXPECT_EQ(input_error([&] { ModelConfig::from_json(bad, "ckpt/model.json"); }),
            "ckpt/model.json:variant: unknown RNN-ED variant 'xq'; expected x, xe, xo or xoe");
  bad = j;
  bad["arch"] = "lstm";
  EXPECT_EQ(input_error([&] { ModelConfig::from_json(bad, "m.json"); }),
            "m.json:arch: unknown RNN-ED architecture 'lstm'; expected fvl or keras");
  bad["arch"] = 1;
  EXPECT_EQ(input_error([&] { ModelConfig::from_json(bad, "m.json"); }), "m.json:arch: must be a string (fvl or keras)");
  bad = j;
  bad.erase("hidden");
  EXPECT_EQ(input_error([&] { ModelConfig::from_json(bad, "m.json"); }), "m.json:hidden: missing");
  bad = j;
  bad["past"] = "ten";
  EXPECT_EQ(input_error([&] { ModelConfig::from_json(bad, "m.json"); }),
            "m.json:past: must be an integer, got \"ten\"");
  bad = j;
  bad["kind"] = "transformer";
  EXPECT_EQ(input_error([&] { ModelConfig::from_json(bad, "m.json"); }),
            "m.json:kind: unknown model kind 'transformer'; expected conv1d, rnn_ed or rnn_ed_cvae");
  EXPECT_EQ(input_error([&] { ModelConfig::from_json(nlohmann::json::array(), "m.json"); }),
            "m.json: model config must be a JSON object");
}

TEST(ModelTarget, OffsetsAreRelativeToTheLastBoxInImageUnits) {
  auto b = two_windows();
  auto t = target_offsets(b);
  ASSERT_EQ(t.sizes(), (std::vector<int64_t>{2, 2, 4}));
  // Window 0, image 200 x 100, X_t0 = (100, 50, 20, 10).
  EXPECT_TRUE(torch::allclose(t[0][0], torch::tensor({10.f / 200, 0.f, 0.f, 0.f})));
  EXPECT_TRUE(torch::allclose(t[0][1], torch::tensor({20.f / 200, 10.f / 100, 20.f / 200, 0.f})));
  // Window 1, image 40 x 80, X_t0 = (10, 20, 4, 8).
  EXPECT_TRUE(torch::allclose(t[1][0], torch::zeros({4})));
  EXPECT_TRUE(torch::allclose(t[1][1], torch::tensor({-10.f / 40, -20.f / 80, -4.f / 40, -8.f / 80})));
  EXPECT_TRUE(torch::allclose(offsets_to_boxes(t, b), b.future_boxes));
  WindowBatch no_future = b;
  no_future.future_boxes = torch::Tensor();
  EXPECT_NE(input_error([&] { target_offsets(no_future); }).find("future_boxes"), std::string::npos);
}

TEST(LearnedPredictor, PredictsBoxesInPixelsAndChecksTheHorizon) {
  torch::manual_seed(0);
  auto model = make_model(ModelConfig::from_cli_name("x", 8, 3, 2));
  LearnedPredictor p(model);
  EXPECT_EQ(p.name(), "RNN-ED-X");
  EXPECT_FALSE(p.uses_flow());
  EXPECT_FALSE(p.uses_ego());
  auto b = two_windows();
  auto boxes = p.predict(b, 2);
  torch::NoGradGuard g;
  EXPECT_TRUE(torch::allclose(boxes, offsets_to_boxes(model->forward(b), b)));
  EXPECT_EQ(input_error([&] { p.predict(b, 5); }), "RNN-ED-X: the model predicts 2 future frames, asked for 5");
  LearnedPredictor conv(make_model(ModelConfig::from_cli_name("conv1d", 8, 10, 10)));
  EXPECT_TRUE(conv.uses_flow());
  EXPECT_TRUE(conv.uses_ego());
  EXPECT_EQ(conv.name(), "Conv1D");
}

namespace {
// A sampling model in miniature: RNN-ED-X's guess plus noise drawn from the caller's generator.
class NoisyModel : public FutureModel {
 public:
  explicit NoisyModel(std::shared_ptr<FutureModel> inner) : inner_(std::move(inner)) {}
  torch::Tensor forward(const WindowBatch& batch) override { return inner_->forward(batch); }
  const ModelConfig& config() const override { return inner_->config(); }
  bool stochastic() const override { return true; }
  torch::Tensor sample(const WindowBatch& batch, int k, torch::Generator& generator) override {
    const torch::Tensor mean = forward(batch);
    std::vector<std::int64_t> shape{k};
    for (auto d : mean.sizes()) shape.push_back(d);
    return mean.unsqueeze(0) + 0.1 * torch::randn(shape, generator, mean.options());
  }

 private:
  std::shared_ptr<FutureModel> inner_;
};
}  // namespace

TEST(Predictor, ManyFuturesAreCopiesForDeterministicModelsAndSeededDrawsForSamplingOnes) {
  torch::manual_seed(0);
  auto model = make_model(ModelConfig::from_cli_name("x", 8, 3, 2));
  LearnedPredictor p(model);
  auto b = two_windows();
  torch::Generator g = make_generator(7);
  EXPECT_FALSE(p.stochastic());
  const torch::Tensor copies = p.predict_samples(b, 2, 5, g);
  ASSERT_EQ(copies.sizes(), (std::vector<int64_t>{5, 2, 2, 4}));
  for (int k = 0; k < 5; ++k) EXPECT_TRUE(torch::equal(copies[k], p.predict(b, 2)));
  EXPECT_THROW(repeat_futures(copies[0], 0), std::invalid_argument);
  // A baseline through the Predictor default.
  const auto linear = find_model("linear");
  ASSERT_TRUE(linear.has_value());
  auto baseline = linear->family->make_baseline(linear->member);
  const torch::Tensor lin = baseline->predict_samples(b, 2, 3, g);
  ASSERT_EQ(lin.sizes(), (std::vector<int64_t>{3, 2, 2, 4}));
  EXPECT_TRUE(torch::equal(lin[2], baseline->predict(b, 2)));

  LearnedPredictor noisy(std::make_shared<NoisyModel>(model));
  EXPECT_TRUE(noisy.stochastic());
  torch::Generator g1 = make_generator(7), g2 = make_generator(7), g3 = make_generator(8);
  const torch::Tensor s1 = noisy.predict_samples(b, 2, 4, g1), s2 = noisy.predict_samples(b, 2, 4, g2),
                      s3 = noisy.predict_samples(b, 2, 4, g3);
  ASSERT_EQ(s1.sizes(), (std::vector<int64_t>{4, 2, 2, 4}));
  EXPECT_TRUE(torch::equal(s1, s2));     // the same generator state, the same futures
  EXPECT_FALSE(torch::equal(s1, s3));    // another seed, other futures
  EXPECT_FALSE(torch::equal(s1[0], s1[1]));
  // In pixels around the deterministic guess: 0.1 normalised units at most a few times W = 200.
  EXPECT_LT((s1 - p.predict(b, 2).unsqueeze(0)).abs().max().item<double>(), 200.0);
  EXPECT_EQ(input_error([&] { noisy.predict_samples(b, 5, 4, g1); }),
            "RNN-ED-X: the model predicts 2 future frames, asked for 5");
}

namespace {
class DuplicateRnnEd : public ModelFamily {
 public:
  std::string kind() const override { return "rnn_ed"; }
  std::string name() const override { return "another RNN-ED"; }
  ModelRole role() const override { return ModelRole::Learned; }
  int order() const override { return 99; }
  const std::vector<Member>& members() const override {
    static const std::vector<Member> m = {{"other", "Other"}};
    return m;
  }
};
}  // namespace

TEST(ModelRegistry, EveryFamilyOnceInTheOrderOfTableII) {
  const std::string rows = model_name_list({ModelRole::Baseline, ModelRole::Learned}, ",");
  EXPECT_EQ(rows.rfind("linear,constaccel,", 0), 0u) << rows;
  EXPECT_NE(rows.find(",conv1d,x,xe,xo,xoe"), std::string::npos) << rows;
  EXPECT_EQ(model_name_list({ModelRole::EgoMotion}), "ego");
  EXPECT_EQ(find_model("RNN-ED-XOE")->cli(), "xoe");
  EXPECT_EQ(find_model("conv1d")->display(), "Conv1D");
  EXPECT_EQ(find_model("ego")->family->role(), ModelRole::EgoMotion);
  EXPECT_FALSE(find_model("lstm").has_value());
  EXPECT_EQ(find_model_family("rnn_ed")->name(), "RNN-ED");
  EXPECT_EQ(find_model_family("transformer"), nullptr);
  EXPECT_EQ(model_names(streaming_models()), "x, xe, xo, xoe, cvae-x, cvae-xe, cvae-xo or cvae-xoe");
  // fvl demo trains every learned model but the CVAE's XE and XO.
  EXPECT_EQ(model_names(demo_models(registered_models({ModelRole::Learned})), ","), "conv1d,x,xe,xo,xoe,cvae-x,cvae-xoe");
  EXPECT_THROW(register_model_family(std::make_unique<DuplicateRnnEd>()), std::logic_error);
}

TEST(ModelRegistry, DefaultsAreEachFamilysOwn) {
  EXPECT_EQ(ModelConfig::defaults("conv1d").hidden, 128);  // Yagi et al.'s released widths
  EXPECT_EQ(ModelConfig::defaults("xoe").hidden, 512);     // the paper's GRU size
  EXPECT_EQ(ModelConfig::defaults("xoe").horizon(), Horizon{});
  EXPECT_EQ(input_error([] { ModelConfig::defaults("ego"); }),
            "`model`: unknown model 'ego'; expected conv1d, x, xe, xo, xoe, cvae-x, cvae-xe, cvae-xo or cvae-xoe");
  // Streaming is the family's: RNN-ED's model is a StreamingModel, Conv1D's is not.
  EXPECT_NE(LearnedPredictor(make_model(ModelConfig::from_cli_name("xo", 8, 4, 3))).streaming_model(), nullptr);
  EXPECT_EQ(LearnedPredictor(make_model(ModelConfig::from_cli_name("conv1d", 8, 10, 10))).streaming_model(), nullptr);
  // The family's keys travel through JSON; the others do not appear.
  EXPECT_FALSE(ModelConfig::from_cli_name("conv1d", 8, 10, 10).to_json().contains("variant"));
  EXPECT_EQ(ModelConfig::from_json(ModelConfig::from_cli_name("xe", 8, 10, 10).to_json(), "m").cli_name(), "xe");
}

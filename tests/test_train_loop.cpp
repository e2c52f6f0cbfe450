// The training loop and the run folder: the loss goes down on data whose future follows from its
// past; same seed -> same weights; a run stopped and resumed ends exactly where an uninterrupted
// run ends (with box jitter too); the validation split is by video; the box jitter has the asked
// statistics, leaves the future alone and is off by default; bad data and bad resumes are clear errors.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <set>
#include <sstream>
#include <tuple>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/kernels/gemm.hpp"
#include "fvl/train/adam.hpp"
#include "fvl/train/jitter.hpp"
#include "fvl/models/checkpoint_file.hpp"
#include "fvl/train/run.hpp"
#include "fvl/train/trainer.hpp"
#include "support/progress_recorder.hpp"
#include "support/test_support.hpp"
#include "train_fixtures.hpp"

namespace fvl {
namespace {
namespace fs = std::filesystem;
using test::TempDir;
using test::tiny_config;

using test::input_error;

class TrainLoop : public ::testing::Test {
 protected:
  static TrainDataOptions data_options() {
    TrainDataOptions d;
    d.spec = WindowSpec{4, 3, 2};
    d.val_fraction = 0.25;
    return d;
  }
  static RunConfig run_config(int epochs, std::uint64_t seed = 5) {
    RunConfig c;
    c.data = "generated";
    c.model = tiny_config(Variant::X, 8, 4, 3);
    c.train.epochs = epochs;
    c.train.batch = 16;
    c.train.lr = 0.01;
    c.train.seed = seed;
    c.data_options = data_options();
    return c;
  }
  static const TrainingData& data() {
    static const TrainingData d = prepare_training_data(test::generated_tracks(8, 4, 30), data_options(), 5, "gen");
    return d;
  }
};

TEST(TrainingLoss, ByHand) {
  // Two windows, one step: errors (3, 4, 0, 0) and (0, 0, 0, 0) in normalised offsets.
  const auto target = torch::zeros({2, 1, 4});
  const auto predicted = torch::tensor({3.f, 4.f, 0.f, 0.f, 0.f, 0.f, 0.f, 0.f}).view({2, 1, 4});
  // Euclidean: mean of the norms (5 + 0) / 2; RMSE: sqrt(25 / 8).
  const WindowLoss euclidean = offset_loss(Loss::Euclidean, predicted, target);
  const WindowLoss rmse = offset_loss(Loss::Rmse, predicted, target);
  EXPECT_NEAR(objective(euclidean).item<double>(), 2.5, 1e-6);
  EXPECT_NEAR(objective(rmse).item<double>(), std::sqrt(25.0 / 8), 1e-6);
  // Per window, so ranks can add them: the norms 5 and 0; the mean squares 25/4 and 0, rooted after the mean.
  EXPECT_NEAR(euclidean.per_window[0].item<double>(), 5.0, 1e-6);
  EXPECT_NEAR(euclidean.per_window[1].item<double>(), 0.0, 1e-5);
  EXPECT_FALSE(euclidean.root);
  EXPECT_NEAR(rmse.per_window[0].item<double>(), 25.0 / 4, 1e-6);
  EXPECT_TRUE(rmse.root);
  EXPECT_TRUE(torch::equal(euclidean.offsets, predicted));
  // A zero error has a finite gradient.
  auto p = torch::zeros({1, 1, 4}, torch::requires_grad());
  objective(offset_loss(Loss::Euclidean, p, torch::zeros({1, 1, 4}))).backward();
  EXPECT_TRUE(torch::isfinite(p.grad()).all().item<bool>());
  EXPECT_EQ(parse_loss("euclidean", "--loss"), Loss::Euclidean);
  EXPECT_EQ(input_error([] { parse_loss("l1", "--loss"); }), "--loss: unknown loss 'l1' (expected rmse or euclidean)");
  // Runs written before the option trained with the RMSE.
  EXPECT_EQ(TrainOptions::from_json({{"epochs", 1}, {"batch", 2}, {"lr", 0.1}, {"seed", 3}}, "config.json").loss,
            Loss::Rmse);
  EXPECT_EQ(TrainOptions::from_json(TrainOptions{}.to_json(), "config.json").loss, Loss::Euclidean);
}

class LossGoesDown : public TrainLoop, public ::testing::WithParamInterface<Loss> {};

TEST_P(LossGoesDown, OnDataWhoseFutureFollowsFromItsPast) {
  torch::manual_seed(1);
  auto model = test::make_tiny(tiny_config());
  TrainOptions o;
  o.epochs = 12;
  o.batch = 16;
  o.lr = 0.01;
  o.loss = GetParam();
  Trainer trainer(model, o, data().train, data().val);
  const Validation before = validate(*model, data().val);
  while (!trainer.finished()) trainer.run_epoch();
  const auto& h = trainer.history();
  ASSERT_EQ(h.size(), 12u);
  EXPECT_LT(h.back().train_rmse, 0.5 * h.front().train_rmse);
  const EpochStats& best = *trainer.best();
  EXPECT_LT(best.val_rmse, 0.3 * before.rmse);
  EXPECT_LT(best.val_ade_px, 0.3 * before.ade_px);
  // The best epoch is the one with the least validation RMSE.
  for (const auto& s : h) EXPECT_LE(best.val_rmse, s.val_rmse);
  EXPECT_EQ(trainer.best_epoch(), best.epoch);
}

INSTANTIATE_TEST_SUITE_P(BothLosses, LossGoesDown, ::testing::Values(Loss::Rmse, Loss::Euclidean),
                         [](const auto& info) { return to_string(info.param); });

TEST_F(TrainLoop, ValidationFiguresByHand) {
  // A model that predicts zero offsets: ADE/FDE are the mean distances of the true future centres
  // from the last observed centre.
  WindowBatch b;
  b.past_boxes = torch::zeros({2, 4, 4});
  b.past_boxes.select(1, 3).copy_(torch::tensor({{100.f, 100.f, 10.f, 10.f}, {200.f, 50.f, 20.f, 20.f}}));
  b.future_boxes = torch::zeros({2, 3, 4});
  b.future_boxes.index_put_({0}, torch::tensor({{103.f, 104.f, 10.f, 10.f}, {106.f, 108.f, 10.f, 10.f},
                                                {109.f, 112.f, 10.f, 10.f}}));
  b.future_boxes.index_put_({1}, torch::tensor({{200.f, 50.f, 20.f, 20.f}, {200.f, 50.f, 20.f, 20.f},
                                                {200.f, 50.f, 20.f, 20.f}}));
  b.image_size = torch::tensor({{400.f, 200.f}, {400.f, 200.f}});
  struct Zero : FutureModel {
    ModelConfig c = tiny_config(Variant::X, 1, 4, 3);
    torch::Tensor forward(const WindowBatch& w) override { return torch::zeros({w.size(), 3, 4}); }
    const ModelConfig& config() const override { return c; }
  } zero;
  const Validation v = validate(zero, b, /*chunk=*/1);
  // Window 0: displacements 5, 10, 15 px -> ADE 10, FDE 15; window 1: all 0.
  EXPECT_NEAR(v.ade_px, 5.0, 1e-5);
  EXPECT_NEAR(v.fde_px, 7.5, 1e-5);
  // Normalised offsets of window 0: dx/400, dy/200 = (3,4),(6,8),(9,12) px; 24 entries in all.
  const double sq = (9.0 + 36 + 81) / (400.0 * 400) + (16.0 + 64 + 144) / (200.0 * 200);
  EXPECT_NEAR(v.rmse, std::sqrt(sq / 24), 1e-7);
}

TEST_F(TrainLoop, SameSeedSameWeightsOtherSeedOthers) {
  const auto train = [&](std::uint64_t seed) {
    torch::manual_seed(seed);
    auto model = test::make_tiny(tiny_config());
    TrainOptions o;
    o.epochs = 2;
    o.batch = 16;
    o.lr = 0.01;
    o.seed = seed;
    Trainer t(model, o, data().train, data().val);
    while (!t.finished()) t.run_epoch();
    return model;
  };
  auto a = train(11), b = train(11), c = train(12);
  EXPECT_EQ(test::max_param_difference(*a, *b), 0.0);
  EXPECT_GT(test::max_param_difference(*a, *c), 1e-4);
}

TEST_F(TrainLoop, PermutationsArePermutationsAndDiffer) {
  torch::manual_seed(1);
  TrainOptions o;
  Trainer t(test::make_tiny(tiny_config()), o, data().train, data().val);
  const torch::Tensor p1 = t.next_permutation(), p2 = t.next_permutation();
  const auto n = data().train.size();
  EXPECT_TRUE(torch::equal(std::get<0>(p1.sort()), torch::arange(n, torch::kLong)));
  EXPECT_TRUE(torch::equal(std::get<0>(p2.sort()), torch::arange(n, torch::kLong)));
  EXPECT_FALSE(torch::equal(p1, p2));
}

// A run "killed" after epoch 2 and resumed ends bit for bit where the uninterrupted run ends.
void expect_seamless_resume(const RunConfig& config, const TrainingData& data) {
  TempDir dir("fvl-train");
  const RunResult whole = train_run(dir / "whole", config, data, {}, test::make_tiny);
  ASSERT_EQ(whole.epochs, 5);

  RunControl first;
  first.stop_after = 2;  // "killed" after epoch 2
  const RunResult part = train_run(dir / "split", config, data, first, test::make_tiny);
  ASSERT_EQ(part.epochs, 2);
  torch::manual_seed(12345);  // whatever the process did in between
  RunControl again;
  again.resume = true;
  const RunResult resumed = train_run(dir / "split", config, data, again, test::make_tiny);
  EXPECT_EQ(resumed.resumed_from, 2);
  ASSERT_EQ(resumed.epochs, 5);
  EXPECT_EQ(test::max_param_difference(*whole.model, *resumed.model), 0.0);
  EXPECT_EQ(whole.best_epoch, resumed.best_epoch);
  EXPECT_EQ(whole.best.val_rmse, resumed.best.val_rmse);

  // The files agree too: best.pt holds the same weights, loss.csv the same figures.
  for (const char* f : {"best.pt", "last.pt"}) {
    auto a = test::make_tiny(config.model), b = test::make_tiny(config.model);
    CheckpointFile ca = read_checkpoint(dir / "whole" / f), cb = read_checkpoint(dir / "split" / f);
    load_model_state(*a, ca);
    load_model_state(*b, cb);
    EXPECT_EQ(test::max_param_difference(*a, *b), 0.0) << f;
  }
  const auto strip_seconds = [](const std::string& csv) {
    std::string out;
    std::istringstream in(csv);
    for (std::string line; std::getline(in, line);) out += line.substr(0, line.rfind(',')) + "\n";
    return out;
  };
  EXPECT_EQ(strip_seconds(read_file(dir / "whole" / "loss.csv")), strip_seconds(read_file(dir / "split" / "loss.csv")));
  for (const char* f : {"config.json", "loss.png", "val_error.png", "best.pt", "last.pt"})
    EXPECT_TRUE(fs::exists(dir / "split" / f)) << f;
}

TEST_F(TrainLoop, ResumeEndsWhereAnUninterruptedRunEnds) { expect_seamless_resume(run_config(5), data()); }

// The jitter of an epoch is a function of its seed and the epoch: a resume draws the same.
TEST_F(TrainLoop, ResumeWithJitterEndsWhereAnUninterruptedRunEnds) {
  RunConfig config = run_config(5);
  config.train.jitter.centre = 0.03;
  config.train.jitter.outliers = 0.1;
  config.train.jitter.seed = 21;
  expect_seamless_resume(config, data());
}

TEST_F(TrainLoop, ResumeCanExtendAFinishedRun) {
  TempDir dir("fvl-train");
  const RunResult four = train_run(dir / "four", run_config(4), data(), {}, test::make_tiny);
  train_run(dir / "two", run_config(2), data(), {}, test::make_tiny);
  RunControl resume;
  resume.resume = true;
  const RunResult extended = train_run(dir / "two", run_config(4), data(), resume, test::make_tiny);
  EXPECT_EQ(extended.epochs, 4);
  EXPECT_EQ(test::max_param_difference(*four.model, *extended.model), 0.0);
  // Fewer epochs than done is an error.
  const std::string msg = input_error([&] { train_run(dir / "two", run_config(3), data(), resume, test::make_tiny); });
  EXPECT_NE(msg.find("has done 4 epochs already, more than `epochs=3`"), std::string::npos) << msg;
}

TEST_F(TrainLoop, ResumeRefusesOtherSettingsAndOtherData) {
  TempDir dir("fvl-train");
  train_run(dir / "run", run_config(1), data(), {}, test::make_tiny);
  RunControl resume;
  resume.resume = true;
  const fs::path last = dir / "run" / "last.pt";

  RunConfig hidden = run_config(2);
  hidden.model.hidden = 16;
  std::string msg = input_error([&] { train_run(dir / "run", hidden, data(), resume, test::make_tiny); });
  EXPECT_NE(msg.find(last.string()), std::string::npos) << msg;
  EXPECT_NE(msg.find("RNN-ED-X hidden 8 past 4 future 3, but RNN-ED-X hidden 16 past 4 future 3 was asked"),
            std::string::npos)
      << msg;

  RunConfig variant = run_config(2);
  variant.model.variant = Variant::XE;
  msg = input_error([&] { train_run(dir / "run", variant, data(), resume, test::make_tiny); });
  EXPECT_NE(msg.find("but RNN-ED-XE hidden 8"), std::string::npos) << msg;

  RunConfig lr = run_config(2);
  lr.train.lr = 0.02;
  msg = input_error([&] { train_run(dir / "run", lr, data(), resume, test::make_tiny); });
  EXPECT_NE(msg.find("trained with `lr` 0.01, but 0.02 was asked"), std::string::npos) << msg;

  RunConfig loss = run_config(2);
  loss.train.loss = Loss::Rmse;
  msg = input_error([&] { train_run(dir / "run", loss, data(), resume, test::make_tiny); });
  EXPECT_NE(msg.find("trained with `loss` euclidean, but rmse was asked"), std::string::npos) << msg;

  RunConfig precision = run_config(2);
  precision.train.precision = kernels::Precision::Bf16;
  msg = input_error([&] { train_run(dir / "run", precision, data(), resume, test::make_tiny); });
  EXPECT_NE(msg.find("trained with `precision` fp32, but bf16 was asked"), std::string::npos) << msg;

  RunConfig jitter = run_config(2);
  jitter.train.jitter.centre = 0.02;
  msg = input_error([&] { train_run(dir / "run", jitter, data(), resume, test::make_tiny); });
  EXPECT_NE(msg.find("trained with `jitter` none, but {\"centre\":0.02,"), std::string::npos) << msg;

  RunConfig stride = run_config(2);
  stride.data_options.spec.stride = 1;
  msg = input_error([&] { train_run(dir / "run", stride, data(), resume, test::make_tiny); });
  EXPECT_NE(msg.find("the run was started with windows"), std::string::npos) << msg;

  const TrainingData other =
      prepare_training_data(test::generated_tracks(8, 4, 30, /*seed=*/8), data_options(), 5, "gen");
  msg = input_error([&] { train_run(dir / "run", run_config(2), other, resume, test::make_tiny); });
  EXPECT_NE(msg.find("the data changed since the run started"), std::string::npos) << msg;

  // best.pt holds a model only.
  Trainer t(test::make_tiny(run_config(2).model), run_config(2).train, data().train, data().val);
  msg = input_error([&] { t.restore_state(dir / "run" / "best.pt"); });
  EXPECT_NE(msg.find("holds a model only"), std::string::npos) << msg;
}

TEST_F(TrainLoop, FreshRunRefusesAFolderHoldingARun) {
  TempDir dir("fvl-train");
  train_run(dir / "run", run_config(1), data(), {}, test::make_tiny);
  std::string msg = input_error([&] { train_run(dir / "run", run_config(1), data(), {}, test::make_tiny); });
  EXPECT_NE(msg.find("already holds a training run (epoch 1 of 1): continue it (`resume`)"), std::string::npos) << msg;
  RunControl overwrite;
  overwrite.overwrite = true;
  EXPECT_EQ(train_run(dir / "run", run_config(2), data(), overwrite, test::make_tiny).epochs, 2);

  RunControl resume;
  resume.resume = true;
  msg = input_error([&] { train_run(dir / "empty", run_config(1), data(), resume, test::make_tiny); });
  EXPECT_NE(msg.find("nothing to resume"), std::string::npos) << msg;
}

TEST_F(TrainLoop, TruncatedLastCheckpointIsAnErrorNotACrash) {
  TempDir dir("fvl-train");
  train_run(dir / "run", run_config(1), data(), {}, test::make_tiny);
  const fs::path last = dir / "run" / "last.pt";
  const std::string bytes = read_file(last);
  write_file_atomic(last, std::string_view(bytes).substr(0, bytes.size() * 2 / 3));
  RunControl resume;
  resume.resume = true;
  const std::string msg = input_error([&] { train_run(dir / "run", run_config(2), data(), resume, test::make_tiny); });
  EXPECT_NE(msg.find(last.string() + ": truncated"), std::string::npos) << msg;
}

TEST_F(TrainLoop, LossCurveCsvAndConfig) {
  TempDir dir("fvl-train");
  train_run(dir / "run", run_config(3), data(), {}, test::make_tiny);
  const std::string csv = read_file(dir / "run" / "loss.csv");
  std::istringstream in(csv);
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "epoch,train_rmse,val_rmse,val_ade_px,val_fde_px,seconds");
  int rows = 0;
  while (std::getline(in, line)) EXPECT_EQ(line.substr(0, 2), std::to_string(++rows) + ",");
  EXPECT_EQ(rows, 3);
  const RunConfig back = read_run_config(dir / "run");
  EXPECT_EQ(back.train.epochs, 3);
  EXPECT_EQ(back.model.hidden, 8);
  EXPECT_EQ(back.data_options.spec.stride, 2);
  EXPECT_NE(input_error([&] { read_run_config(dir / "nowhere"); }).find("has no config.json"), std::string::npos);
}

TEST(LossCurve, CsvByHand) {
  EpochStats a;
  a.epoch = 1;
  a.train_rmse = 0.5;
  a.val_rmse = 0.25;
  a.val_ade_px = 12.5;
  a.val_fde_px = 20;
  a.seconds = 1.234;
  EpochStats b;  // no validation split
  b.epoch = 2;
  b.train_rmse = 0.125;
  EXPECT_EQ(loss_curve_csv({a, b}),
            "epoch,train_rmse,val_rmse,val_ade_px,val_fde_px,seconds\n"
            "1,0.5,0.25,12.5,20,1.23\n"
            "2,0.125,nan,nan,nan,0.00\n");
}

TEST(ValidationSplit, ByVideoSeededAndSizedInWindows) {
  std::vector<std::string> ten;  // one window per video
  for (int i = 0; i < 10; ++i) ten.push_back("s" + std::to_string(i));
  const auto a = choose_validation_videos(ten, 0.15, 1);
  EXPECT_EQ(a.size(), 2u);  // 2 <= 1.5 * 1.5 windows < 3
  EXPECT_EQ(a, choose_validation_videos(ten, 0.15, 1));
  EXPECT_TRUE(std::is_sorted(a.begin(), a.end()));
  std::set<std::vector<std::string>> seen;
  for (std::uint64_t s = 0; s < 20; ++s) seen.insert(choose_validation_videos(ten, 0.15, s));
  EXPECT_GT(seen.size(), 5u);  // the seed chooses
  // Counted in windows: "big" (8 windows) exceeds 1.5 x 20% of 12, so the small ones are taken.
  std::vector<std::string> skewed(8, "big");
  for (const char* v : {"a", "b", "c", "d"}) skewed.push_back(v);
  for (std::uint64_t s = 0; s < 10; ++s) {
    const auto v = choose_validation_videos(skewed, 0.2, s);
    EXPECT_EQ(v.size(), 3u);  // 3 windows <= 3.6 < 4
    EXPECT_EQ(std::count(v.begin(), v.end(), "big"), 0);
  }
  // Stops once the share is reached: of ten 1-window videos at 30% (bound 4.5), 3 are held out, not 4.
  for (std::uint64_t s = 0; s < 10; ++s) EXPECT_EQ(choose_validation_videos(ten, 0.3, s).size(), 3u);
  EXPECT_EQ(choose_validation_videos({"a", "b", "b"}, 0.1, 1), std::vector<std::string>{"a"});  // none fits: smallest
  EXPECT_EQ(choose_validation_videos({"a", "b"}, 0.9, 1).size(), 1u);  // at most n - 1
  EXPECT_TRUE(choose_validation_videos({"a", "a"}, 0.5, 1).empty());   // one video: none
  EXPECT_TRUE(choose_validation_videos(ten, 0.0, 1).empty());
}

TEST(TrainingDataPrep, ValidationWindowsComeFromTrainVideosOnly) {
  TrackSet set = test::generated_tracks(6, 3, 20, 7, Split::Train, "train");
  const TrackSet test_side = test::generated_tracks(2, 3, 20, 8, Split::Test, "test");
  set.videos.insert(set.videos.end(), test_side.videos.begin(), test_side.videos.end());
  set.tracks.insert(set.tracks.end(), test_side.tracks.begin(), test_side.tracks.end());
  TrainDataOptions o;
  o.spec = WindowSpec{4, 3, 1};
  o.val_fraction = 0.3;  // 6 videos of 42 windows: 2 videos (84 <= 1.5 * 0.3 * 252 = 113.4)
  const TrainingData d = prepare_training_data(set, o, 3, "gen");
  EXPECT_EQ(d.val_videos.size(), 2u);
  EXPECT_EQ(d.train_videos.size(), 4u);
  for (const auto& v : d.val_videos) {
    EXPECT_EQ(v.rfind("train", 0), 0u) << v;
    EXPECT_EQ(std::count(d.train_videos.begin(), d.train_videos.end(), v), 0);
  }
  for (const auto& v : d.train_videos) EXPECT_EQ(v.rfind("train", 0), 0u) << v;
  // 20 frames, windows of 7 at stride 1: 14 per track, 3 tracks per video.
  EXPECT_EQ(d.train_windows, 4 * 3 * 14);
  EXPECT_EQ(d.val_windows, 2 * 3 * 14);
  EXPECT_EQ(d.train.size(), d.train_windows);

  o.max_windows = 50;
  const TrainingData capped = prepare_training_data(set, o, 3, "gen");
  EXPECT_EQ(capped.train_windows, 50);
  EXPECT_EQ(capped.val_windows, 50);
  o.flip = true;
  EXPECT_EQ(prepare_training_data(set, o, 3, "gen").train.size(), 100);
}

TEST(TrainingDataPrep, BadDataNamesThePlace) {
  TrainDataOptions o;
  o.spec = WindowSpec{4, 3, 1};
  const TrackSet only_test = test::generated_tracks(2, 2, 20, 7, Split::Test);
  std::string msg = input_error([&] { prepare_training_data(only_test, o, 0, "store/x"); });
  EXPECT_NE(msg.find("store/x: no tracks on the train side of the split"), std::string::npos) << msg;
  const TrackSet short_tracks = test::generated_tracks(2, 2, 6, 7);
  msg = input_error([&] { prepare_training_data(short_tracks, o, 0, "store/y"); });
  EXPECT_NE(msg.find("store/y: the 4 train tracks give no window of 4 past + 3 future"), std::string::npos) << msg;

  // A model that needs flow or ego-motion the data lacks.
  const TrainingData d = prepare_training_data(test::generated_tracks(2, 2, 20), o, 0, "gen");
  msg = input_error([&] { check_model_inputs(tiny_config(Variant::XO), d.train, "store/z"); });
  EXPECT_NE(msg.find("store/z: RNN-ED-XO needs the flow feature O"), std::string::npos) << msg;
  msg = input_error([&] { check_model_inputs(tiny_config(Variant::XE), d.train, "store/z"); });
  EXPECT_NE(msg.find("RNN-ED-XE needs the ego-motion E"), std::string::npos) << msg;
  EXPECT_EQ(input_error([&] { check_model_inputs(tiny_config(Variant::X), d.train, "store/z"); }), "");
}

TEST(Flip, MirrorsBoxesFlowAndEgoByHand) {
  WindowBatch b;
  b.past_boxes = torch::tensor({100.f, 50.f, 20.f, 10.f}).view({1, 1, 4});
  b.future_boxes = torch::tensor({150.f, 60.f, 22.f, 11.f}).view({1, 1, 4});
  b.image_size = torch::tensor({{1000.f, 400.f}});
  b.past_flow = torch::arange(50, torch::kFloat).view({1, 1, 50});
  b.planned_ego = torch::tensor({0.1f, 2.f, 0.5f}).view({1, 1, 3});
  b.past_ego = torch::tensor({-0.2f, -1.f, 0.25f}).view({1, 1, 3});
  const WindowBatch f = flip_horizontal(b);
  EXPECT_TRUE(torch::equal(f.past_boxes, torch::tensor({900.f, 50.f, 20.f, 10.f}).view({1, 1, 4})));
  EXPECT_TRUE(torch::equal(f.future_boxes, torch::tensor({850.f, 60.f, 22.f, 11.f}).view({1, 1, 4})));
  EXPECT_TRUE(torch::equal(f.planned_ego, torch::tensor({-0.1f, 2.f, -0.5f}).view({1, 1, 3})));
  EXPECT_TRUE(torch::equal(f.past_ego, torch::tensor({0.2f, -1.f, -0.25f}).view({1, 1, 3})));
  // Cell (row 0, col 0) = values 0 (u), 1 (v); after the flip it holds cell (0, 4) = 8, 9 with u negated.
  const auto flow = f.past_flow.view({5, 5, 2});
  EXPECT_EQ(flow[0][0][0].item<float>(), -8.f);
  EXPECT_EQ(flow[0][0][1].item<float>(), 9.f);
  EXPECT_EQ(flow[2][4][0].item<float>(), -20.f);  // from (2, 0) = 20, 21
  EXPECT_EQ(flow[2][4][1].item<float>(), 21.f);
  // Twice is the identity; the input is untouched.
  const WindowBatch ff = flip_horizontal(f);
  EXPECT_TRUE(torch::equal(ff.past_flow, b.past_flow));
  EXPECT_TRUE(torch::equal(ff.past_boxes, b.past_boxes));
  EXPECT_EQ(b.past_boxes[0][0][0].item<float>(), 100.f);
}

// Box jitter (train/jitter.hpp).

// [B, tau, 4] boxes of one size at one place.
torch::Tensor jitter_test_boxes(std::int64_t b, std::int64_t tau, float cx, float cy, float w, float h) {
  return torch::tensor({cx, cy, w, h}).repeat({b, tau, 1});
}

TEST(BoxJitter, NoiseHasTheAskedStatisticsFrameByFrame) {
  const torch::Tensor boxes = jitter_test_boxes(4000, 10, 600, 180, 80, 40);
  BoxJitter j;
  j.centre = 0.02;
  j.size = 0.05;
  j.seed = 3;
  const torch::Tensor n = jitter_boxes(boxes, j, 1);
  const torch::Tensor dx = (n.select(2, 0) - 600) / 80, dy = (n.select(2, 1) - 180) / 40;
  const torch::Tensor lw = (n.select(2, 2) / 80).log(), lh = (n.select(2, 3) / 40).log();
  // 40,000 draws each: the std within 2%, the mean within 4 standard errors.
  for (const auto& [x, s] : {std::pair{dx, 0.02}, {dy, 0.02}, {lw, 0.05}, {lh, 0.05}}) {
    EXPECT_NEAR(x.std().item<double>(), s, 0.02 * s);
    EXPECT_NEAR(x.mean().item<double>(), 0.0, 4 * s / 200);
  }
  // Independent frame to frame and across the four coordinates.
  const auto corr = [](const torch::Tensor& a, const torch::Tensor& b) {
    const torch::Tensor x = a - a.mean(), y = b - b.mean();
    return ((x * y).mean() / (x.std() * y.std())).item<double>();
  };
  EXPECT_NEAR(corr(dx.slice(1, 1), dx.slice(1, 0, -1)), 0.0, 0.03);
  EXPECT_NEAR(corr(dx, dy), 0.0, 0.03);
  EXPECT_NEAR(corr(dx, lw), 0.0, 0.03);
  // The centre's noise scales with the frame's own box.
  const torch::Tensor big = jitter_boxes(jitter_test_boxes(4000, 10, 600, 180, 160, 40), j, 1);
  EXPECT_NEAR(((big.select(2, 0) - 600) / 160).std().item<double>(), 0.02, 0.0004);
}

TEST(BoxJitter, OutliersAreTheAskedShareOfFramesScaled) {
  const torch::Tensor boxes = jitter_test_boxes(5000, 10, 600, 180, 100, 50);
  BoxJitter j;
  j.centre = 0.01;
  j.size = 0.01;
  j.outliers = 0.1;
  j.outlier_scale = 8;
  const torch::Tensor n = jitter_boxes(boxes, j, 2);
  const torch::Tensor dx = (n.select(2, 0) - 600) / 100;
  // Variance (1 - p) s^2 + p (k s)^2 = 7.3 s^2.
  EXPECT_NEAR(dx.std().item<double>(), 0.01 * std::sqrt(7.3), 0.0006);
  // Beyond 4 s: 0.006% of the normal frames, P(|N| > 0.5) = 61.7% of the outlier frames.
  const double beyond = (dx.abs() > 0.04).to(torch::kDouble).mean().item<double>();
  EXPECT_NEAR(beyond, 0.1 * 0.617, 0.005);
  // An outlier frame is an outlier in all four coordinates.
  const torch::Tensor lw = (n.select(2, 2) / 100).log();
  const torch::Tensor both = ((dx.abs() > 0.04) & (lw.abs() > 0.04)).to(torch::kDouble);
  EXPECT_NEAR(both.mean().item<double>(), 0.1 * 0.617 * 0.617, 0.004);
}

TEST(BoxJitter, SeededByRunAndEpochInputUntouchedOffDrawsNothing) {
  const torch::Tensor boxes = jitter_test_boxes(50, 10, 300, 100, 40, 20);
  const torch::Tensor copy = boxes.clone();
  BoxJitter j;
  j.centre = 0.05;
  j.seed = 9;
  const torch::Tensor a = jitter_boxes(boxes, j, 1);
  EXPECT_TRUE(torch::equal(boxes, copy));  // a copy, the input untouched
  EXPECT_TRUE(torch::equal(a, jitter_boxes(boxes, j, 1)));
  EXPECT_FALSE(torch::equal(a, jitter_boxes(boxes, j, 2)));
  BoxJitter other = j;
  other.seed = 10;
  EXPECT_FALSE(torch::equal(a, jitter_boxes(boxes, other, 1)));
  // size 0: w and h stay as they were; centre 0: cx and cy do.
  EXPECT_TRUE(torch::equal(a.slice(2, 2), boxes.slice(2, 2)));
  BoxJitter size_only;
  size_only.size = 0.1;
  const torch::Tensor s = jitter_boxes(boxes, size_only, 1);
  EXPECT_TRUE(torch::equal(s.slice(2, 0, 2), boxes.slice(2, 0, 2)));
  EXPECT_FALSE(torch::equal(s.slice(2, 2), boxes.slice(2, 2)));
  // Off: the tensor itself, nothing drawn.
  EXPECT_TRUE(jitter_boxes(boxes, BoxJitter{}, 1).is_same(boxes));
}

TEST(BoxJitter, AShareOfTheWindowsIsPerturbedWithTheNoiseTheyGetAlone) {
  const torch::Tensor boxes = jitter_test_boxes(2000, 10, 300, 100, 40, 20);
  BoxJitter all;
  all.centre = 0.05;
  all.seed = 2;
  BoxJitter some = all;
  some.share = 0.3;
  const torch::Tensor a = jitter_boxes(boxes, all, 3), s = jitter_boxes(boxes, some, 3);
  const torch::Tensor changed = (s != boxes).flatten(1).any(1);
  EXPECT_NEAR(changed.to(torch::kDouble).mean().item<double>(), 0.3, 0.03);
  // Each window as it is, or with the noise the whole-share run gives it.
  const torch::Tensor same = (s == boxes).flatten(1).all(1) | (s == a).flatten(1).all(1);
  EXPECT_TRUE(same.all().item<bool>());
  EXPECT_FALSE(torch::equal(changed, (jitter_boxes(boxes, some, 4) != boxes).flatten(1).any(1)));  // other windows each epoch
  EXPECT_EQ(BoxJitter::from_json(some.to_json(), "f").share, 0.3);
  EXPECT_FALSE(all.to_json().contains("share"));  // the record of whole-share runs as before the setting
}

TEST(BoxJitter, SettingsRoundTripAndBadValuesNameTheSetting) {
  BoxJitter j;
  j.centre = 0.013;
  j.size = 0.016;
  j.outliers = 0.05;
  j.outlier_scale = 5;
  j.seed = 42;
  const BoxJitter r = BoxJitter::from_json(j.to_json(), "config.json:train:jitter");
  EXPECT_EQ(r.to_json(), j.to_json());
  EXPECT_FALSE(BoxJitter{}.enabled());
  for (const auto& [key, value, expected] :
       {std::tuple{"centre", -0.1, "`jitter` must be a number >= 0"}, {"size", std::nan(""), "`jitter_size` must be"},
        {"outliers", 1.5, "`jitter_outliers` is a share of frames, at most 1"},
        {"outlier_scale", -1.0, "`jitter_outlier_scale` must be"},
        {"share", 2.0, "`jitter_share` is a share of windows, at most 1"}}) {
    nlohmann::json bad = j.to_json();
    bad[key] = value;
    const std::string msg = input_error([&] { BoxJitter::from_json(bad, "config.json:train:jitter"); });
    EXPECT_NE(msg.find("config.json:train:jitter"), std::string::npos) << msg;
    EXPECT_NE(msg.find(expected), std::string::npos) << msg;
  }
  nlohmann::json missing = j.to_json();
  missing.erase("seed");
  EXPECT_NE(input_error([&] { BoxJitter::from_json(missing, "f"); }).find("bad box jitter"), std::string::npos);
}

TEST_F(TrainLoop, JitterPerturbsThePastAfreshEachEpochAndTheTargetsFollowTheTrueFuture) {
  torch::manual_seed(1);
  TrainOptions o;
  o.jitter.centre = 0.05;
  o.jitter.size = 0.05;
  o.jitter.seed = 4;
  const WindowBatch& train = data().train;
  Trainer t(test::make_tiny(tiny_config()), o, train, data().val);
  const auto [w1, y1] = t.epoch_windows(1);
  const auto [w2, y2] = t.epoch_windows(2);
  EXPECT_FALSE(torch::equal(w1.past_boxes, train.past_boxes));
  EXPECT_FALSE(torch::equal(w1.past_boxes, w2.past_boxes));
  EXPECT_TRUE(torch::equal(w1.past_boxes, t.epoch_windows(1).first.past_boxes));
  EXPECT_TRUE(torch::equal(w1.future_boxes, train.future_boxes));
  EXPECT_TRUE(torch::equal(w1.image_size, train.image_size));
  // The targets lead from the perturbed last box to the true future.
  EXPECT_TRUE(torch::equal(y1, target_offsets(w1)));
  EXPECT_TRUE(torch::allclose(offsets_to_boxes(y1, w1), train.future_boxes, 1e-5, 1e-3));
  EXPECT_FALSE(torch::equal(y1, target_offsets(train)));
  // A jittered run learns other weights than a plain one from the same seed.
  const auto weights = [&](const TrainOptions& options) {
    torch::manual_seed(3);
    auto model = test::make_tiny(tiny_config());
    TrainOptions run = options;
    run.epochs = 2;
    run.batch = 16;
    run.lr = 0.01;
    Trainer r(model, run, train, data().val);
    while (!r.finished()) r.run_epoch();
    return model;
  };
  EXPECT_GT(test::max_param_difference(*weights(o), *weights(TrainOptions{})), 1e-4);
}

TEST_F(TrainLoop, JitterOffIsTheTrainingOfBefore) {
  // Off (no centre or size noise) whatever its other fields: the windows themselves, nothing
  // drawn, the same weights, and the run's record without the entry (as runs before it).
  TrainOptions o;
  o.jitter.outliers = 0.5;
  o.jitter.seed = 77;
  torch::manual_seed(1);
  Trainer t(test::make_tiny(tiny_config()), o, data().train, data().val);
  const auto [w, y] = t.epoch_windows(1);
  EXPECT_TRUE(w.past_boxes.is_same(data().train.past_boxes));
  EXPECT_TRUE(y.is_same(t.epoch_windows(2).second));
  EXPECT_FALSE(o.to_json().contains("jitter"));
  EXPECT_EQ(o.to_json(), TrainOptions{}.to_json());
  o.jitter.centre = 0.01;
  EXPECT_EQ(TrainOptions::from_json(o.to_json(), "f").jitter.to_json(), o.jitter.to_json());
  // A bad jitter is refused before training.
  o.jitter.centre = -1;
  EXPECT_NE(input_error([&] { Trainer(test::make_tiny(tiny_config()), o, data().train, data().val); })
                .find("`jitter` must be a number >= 0"),
            std::string::npos);
}

TEST_F(TrainLoop, ProgressGoesToTheInstalledSinkAndNowhereElse) {
  TempDir dir("fvl-train-progress");
  testing::internal::CaptureStderr();
  testing::internal::CaptureStdout();
  train_run(dir / "quiet", run_config(1), data(), {}, test::make_tiny);
  EXPECT_EQ(testing::internal::GetCapturedStdout(), "");
  EXPECT_EQ(testing::internal::GetCapturedStderr(), "");

  const auto recorder = std::make_shared<test::ProgressRecorder>();
  const ScopedProgressSink scope(recorder);
  train_run(dir / "heard", run_config(2), data(), {}, test::make_tiny);
  const auto tasks = recorder->tasks();
  ASSERT_EQ(tasks.size(), 2u);
  const std::int64_t n = data().train.size();
  for (int e = 0; e < 2; ++e) {
    const auto& t = tasks[static_cast<std::size_t>(e)];
    EXPECT_EQ(t.label, "epoch " + std::to_string(e + 1) + "/2");
    EXPECT_EQ(t.unit, "samples");
    EXPECT_EQ(t.begin_total, n);
    EXPECT_EQ(t.done, n);
    EXPECT_EQ(t.updates, static_cast<std::int64_t>(mini_batches(n, 16).size())) << "one event per mini-batch";
    EXPECT_EQ(t.finishes, 1);
    EXPECT_NE(t.status.find("| val "), std::string::npos) << t.status;
  }
}

// The fused Adam is libtorch's Adam: the same updates (up to float rounding), the same state and
// checkpoint format both ways.
TEST(FusedAdam, FollowsTorchsAdamAndSharesItsState) {
  torch::manual_seed(41);
  const std::vector<int64_t> sizes{1, 7, 100000, 33};  // one large enough to split over threads
  std::vector<torch::Tensor> a, b;
  for (int64_t n : sizes) {
    a.push_back(torch::randn({n}).requires_grad_());
    b.push_back(a.back().detach().clone().requires_grad_());
  }
  const auto options = torch::optim::AdamOptions(0.003);
  FusedAdam fused(a, options);
  torch::optim::Adam reference(b, options);
  for (int step = 0; step < 5; ++step) {
    for (size_t i = 0; i < a.size(); ++i) {
      const torch::Tensor g = torch::randn({sizes[i]}) * (step + 1);
      a[i].mutable_grad() = g.clone();
      b[i].mutable_grad() = g.clone();
    }
    const auto version = a[2]._version();
    fused.step();
    reference.step();
    EXPECT_GT(a[2]._version(), version);  // packed-weight caches see the update
    for (size_t i = 0; i < a.size(); ++i)
      EXPECT_LT((a[i] - b[i]).abs().max().item<double>(), 2e-6) << "step " << step << " parameter " << i;
  }
  // Its saved state continues in libtorch's Adam and the other way round.
  std::stringstream fused_state, torch_state;
  {
    torch::serialize::OutputArchive out;
    fused.save(out);
    out.save_to(fused_state);
    torch::serialize::OutputArchive out2;
    reference.save(out2);
    out2.save_to(torch_state);
  }
  std::vector<torch::Tensor> c, d;
  for (size_t i = 0; i < a.size(); ++i) {
    c.push_back(a[i].detach().clone().requires_grad_());
    d.push_back(a[i].detach().clone().requires_grad_());
  }
  torch::optim::Adam from_fused(c, options);
  FusedAdam from_torch(d, options);
  torch::serialize::InputArchive in, in2;
  in.load_from(fused_state);
  from_fused.load(in);
  in2.load_from(torch_state);
  from_torch.load(in2);
  for (size_t i = 0; i < a.size(); ++i) {
    const torch::Tensor g = torch::randn({sizes[i]});
    c[i].mutable_grad() = g.clone();
    d[i].mutable_grad() = g.clone();
  }
  from_fused.step();
  from_torch.step();
  for (size_t i = 0; i < a.size(); ++i) EXPECT_LT((c[i] - d[i]).abs().max().item<double>(), 2e-6) << i;
}

// The AVX-512 step and the scalar one give the same bits (no fused multiply-add), over arrays
// whose sizes leave vector tails and whose sum is split across threads mid-array; so a run does
// not depend on the CPU it trained on.
TEST(FusedAdam, VectorAndScalarStepsAgreeBitForBit) {
  if (!kernels::avx512_supported()) GTEST_SKIP() << "this CPU has no AVX-512: only the scalar step runs";
  const std::vector<int64_t> sizes{1, 15, 17, 70001, 3, 100000};
  auto run = [&](bool vector) {
    torch::manual_seed(7);
    std::vector<torch::Tensor> p;
    for (int64_t n : sizes) p.push_back(torch::randn({n}).requires_grad_());
    FusedAdam opt(p, torch::optim::AdamOptions(0.003));
    kernels::set_avx512(vector);
    for (int step = 0; step < 4; ++step) {
      for (auto& t : p) t.mutable_grad() = torch::randn(t.sizes()) * std::pow(10.0, step - 2);
      opt.step();
    }
    kernels::set_avx512(true);
    return p;
  };
  const auto a = run(true), b = run(false);
  torch::manual_seed(7);
  for (size_t i = 0; i < a.size(); ++i) {
    const torch::Tensor initial = torch::randn({sizes[i]});
    EXPECT_TRUE(torch::equal(a[i], b[i])) << "parameter " << i << ": largest difference "
                                          << (a[i] - b[i]).abs().max().item<double>();
    EXPECT_GT((a[i] - initial).abs().min().item<double>(), 0) << "parameter " << i << " has elements the steps missed";
  }
}

// A bf16 run of RNN-ED learns as an fp32 one does and records its precision; on a CPU without
// AVX512-BF16 it is the fp32 run.
TEST_F(TrainLoop, Bf16RunLearnsAndRecordsItsPrecision) {
  TempDir dir("fvl-train");
  RunConfig fp32 = run_config(6), bf16 = run_config(6);
  bf16.train.precision = kernels::Precision::Bf16;
  const RunResult a = train_run(dir / "fp32", fp32, data(), {});  // RNN-ED-X, hidden 8
  const RunResult b = train_run(dir / "bf16", bf16, data(), {});
  EXPECT_EQ(b.model->precision(), kernels::Precision::Bf16);
  EXPECT_EQ(read_run_config(dir / "bf16").train.precision, kernels::Precision::Bf16);
  EXPECT_EQ(read_run_config(dir / "fp32").train.precision, kernels::Precision::Fp32);
  EXPECT_LT(b.best.val_rmse, 1.2 * a.best.val_rmse);
  EXPECT_GT(b.best.val_rmse, 0.8 * a.best.val_rmse);
  if (kernels::effective(kernels::Precision::Bf16) == kernels::Precision::Fp32) {
    EXPECT_EQ(test::max_param_difference(*a.model, *b.model), 0.0);
  } else {
    EXPECT_GT(test::max_param_difference(*a.model, *b.model), 0.0);
  }
  // The checkpoint is fp32 either way, and says how it was trained (an fp32 run records nothing).
  EXPECT_EQ(read_checkpoint(dir / "bf16" / "best.pt").header.at("train").at("precision"), "bf16");
  EXPECT_FALSE(read_checkpoint(dir / "fp32" / "best.pt").header.at("train").contains("precision"));
  // Either checkpoint runs at either precision: the same boxes up to bf16's rounding.
  const bool bf16_runs = kernels::effective(kernels::Precision::Bf16) == kernels::Precision::Bf16;
  const WindowBatch& val = data().val;
  ASSERT_GT(val.size(), 0);
  for (const char* run : {"bf16", "fp32"}) {
    auto m = make_model(bf16.model);
    CheckpointFile best = read_checkpoint(dir / run / "best.pt");
    load_model_state(*m, best);
    for (const auto& p : m->parameters()) EXPECT_EQ(p.scalar_type(), torch::kFloat) << run;
    m->eval();
    torch::NoGradGuard no_grad;
    m->set_precision(kernels::Precision::Fp32);
    const torch::Tensor y32 = m->forward(val);
    m->set_precision(kernels::Precision::Bf16);
    const torch::Tensor y16 = m->forward(val);
    const double scale = y32.abs().max().item<double>();
    ASSERT_GT(scale, 0) << run;
    const double diff = (y16 - y32).abs().max().item<double>();
    if (bf16_runs) {
      EXPECT_GT(diff, 0) << run;  // bf16 ran
      EXPECT_LT(diff, 0.05 * scale) << run;
    } else {
      EXPECT_EQ(diff, 0) << run;
    }
  }
}
}  // namespace
}  // namespace fvl

TEST(MiniBatches, ALastOneUnderHalfABatchJoinsThePrevious) {
  using fvl::mini_batches;
  using B = std::vector<std::pair<std::int64_t, std::int64_t>>;
  EXPECT_EQ(mini_batches(128, 64), (B{{0, 64}, {64, 128}}));
  EXPECT_EQ(mini_batches(129, 64), (B{{0, 64}, {64, 129}}));   // a batch of 1 would be left
  EXPECT_EQ(mini_batches(159, 64), (B{{0, 64}, {64, 159}}));   // 31 < 32
  EXPECT_EQ(mini_batches(160, 64), (B{{0, 64}, {64, 128}, {128, 160}}));  // 32: half, kept
  EXPECT_EQ(mini_batches(10, 64), (B{{0, 10}}));  // one batch, however small
  EXPECT_TRUE(mini_batches(0, 64).empty());
  EXPECT_THROW(mini_batches(10, 0), std::invalid_argument);
}

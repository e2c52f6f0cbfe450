// `fvl train` end to end on a generated track store with the real RNN-ED-X (tiny hidden size):
// the run folder, --resume, the refusals, and loading the run as a Predictor.
#include <gtest/gtest.h>

#include <filesystem>

#include <nlohmann/json.hpp>

#include "fvl/core/io.hpp"
#include "fvl/data/store.hpp"
#include "fvl/kernels/gemm.hpp"
#include "fvl/models/checkpoint.hpp"
#include "fvl/models/checkpoint_file.hpp"
#include "fvl/models/registry.hpp"
#include "support/test_support.hpp"
#include "train_fixtures.hpp"

namespace fvl {
namespace {
namespace fs = std::filesystem;
using test::run_cli;
using test::TempDir;

std::string q(const fs::path& p) { return test::quoted(p); }

// `fvl ARGS` is refused as bad input (exit status 2) with `message` in its output.
void expect_refused(const std::string& args, const std::string& message) {
  const auto r = run_cli(args);
  EXPECT_EQ(r.exit_code, 2) << args << "\n" << r.output;
  EXPECT_NE(r.output.find(message), std::string::npos) << args << "\n" << r.output;
}

TrackSet store_tracks() {
  TrackSet set = test::generated_tracks(6, 3, 30, 7, Split::Train, "train");
  const TrackSet t = test::generated_tracks(2, 3, 30, 8, Split::Test, "test");
  set.videos.insert(set.videos.end(), t.videos.begin(), t.videos.end());
  set.tracks.insert(set.tracks.end(), t.tracks.begin(), t.tracks.end());
  return set;
}

TEST(TrainCli, TrainsResumesAndLoads) {
  TempDir dir("fvl-train-cli");
  write_track_store(dir / "store", store_tracks());
  const fs::path run = dir / "runs" / "x";
  const std::string common = " --past 4 --future 3 --stride 3 --batch 16 --seed 1";
  auto r = run_cli("train --data " + q(dir / "store") + " --model x --hidden 8 --epochs 2 --out " + q(run) + common);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("RNN-ED-X (hidden 8)"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("validation: "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("best epoch "), std::string::npos) << r.output;
  // The baselines beside it, whichever the registry holds.
  EXPECT_NE(r.output.find("--models " + model_name_list({ModelRole::Baseline}, ",") + ",x --checkpoints"), std::string::npos)
      << r.output;
  for (const char* f : {"best.pt", "last.pt", "config.json", "loss.csv", "loss.png", "val_error.png"})
    EXPECT_TRUE(fs::exists(run / f)) << f;
  EXPECT_EQ(read_checkpoint_header(run / "last.pt").at("epoch"), 2);

  // Resume takes the settings from the run; --epochs extends it.
  r = run_cli("train --resume --out " + q(run) + " --epochs 3");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("resumed after epoch 2"), std::string::npos) << r.output;
  EXPECT_EQ(read_checkpoint_header(run / "last.pt").at("epoch"), 3);

  // A changed hidden size on resume, a fresh run over the folder: refused, exit status 2.
  r = run_cli("train --resume --out " + q(run) + " --epochs 4 --hidden 16");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("is RNN-ED-X hidden 8 past 4 future 3, but RNN-ED-X hidden 16"), std::string::npos)
      << r.output;
  r = run_cli("train --data " + q(dir / "store") + " --model x --hidden 8 --epochs 1 --out " + q(run) + common);
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("already holds a training run (epoch 3 of 3)"), std::string::npos) << r.output;

  // Without validation windows the last epoch is the best; said so, not "validation RMSE nan".
  r = run_cli("train --data " + q(dir / "store") + " --model x --hidden 8 --epochs 1 --val-fraction 0 --out " +
              q(dir / "runs" / "noval") + common);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("no validation windows (--val-fraction 0): best.pt is the last epoch, 1"), std::string::npos)
      << r.output;
  EXPECT_EQ(r.output.find("nan"), std::string::npos) << r.output;
  EXPECT_EQ(read_checkpoint_header(dir / "runs" / "noval" / "best.pt").at("epoch"), 1);

  // The run folder as a Predictor, and the same from the best file.
  std::unique_ptr<Predictor> p = load_predictor(run);
  EXPECT_EQ(p->name(), "RNN-ED-X");
  EXPECT_FALSE(p->uses_flow());
  EXPECT_FALSE(p->uses_ego());
  const TrackSet set = store_tracks();
  const WindowSpec spec{4, 3, 1};
  const auto windows = make_windows(set.tracks, spec);
  const WindowBatch batch = make_batch(set.tracks, std::span(windows).first(5), spec);
  const torch::Tensor y = p->predict(batch, 3);
  EXPECT_EQ(y.sizes(), (std::vector<std::int64_t>{5, 3, 4}));
  EXPECT_TRUE(torch::equal(y, load_predictor(run / "best.pt", "x")->predict(batch, 3)));
  EXPECT_TRUE(torch::isfinite(y).all().item<bool>());
}

// --arch keras: the run and its checkpoints are the Keras architecture; a resume keeps it and
// refuses another; Conv1D and unknown names are refused.
TEST(TrainCli, KerasArchitectureIsPartOfTheRun) {
  TempDir dir("fvl-train-cli");
  write_track_store(dir / "store", store_tracks());
  const fs::path run = dir / "runs" / "x";
  const std::string common = " --past 4 --future 3 --stride 3 --batch 16 --seed 1 --hidden 8";
  auto r = run_cli("train --data " + q(dir / "store") + " --model x --arch keras --epochs 1 --out " + q(run) + common);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("RNN-ED-X (hidden 8, arch keras)"), std::string::npos) << r.output;
  EXPECT_EQ(read_checkpoint_header(run / "best.pt").at("model").at("arch"), "keras");
  EXPECT_EQ(load_model(run / "best.pt")->config().arch, RnnEdArch::Keras);
  r = run_cli("train --resume --out " + q(run) + " --epochs 2");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(read_checkpoint_header(run / "last.pt").at("model").at("arch"), "keras");
  r = run_cli("train --resume --out " + q(run) + " --epochs 3 --arch fvl");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find(R"(the run was started with model {"arch":"keras",)"), std::string::npos) << r.output;

  expect_refused("train --data " + q(dir / "store") + " --model conv1d --arch keras --epochs 1 --out " +
                     q(dir / "runs" / "c") + common,
                 "--arch: an option of the RNN-ED models (x, xe, xo, xoe), not of Conv1D");
  expect_refused("train --data " + q(dir / "store") + " --model x --arch lstm --epochs 1 --out " + q(dir / "runs" / "l") + common,
                 "unknown RNN-ED architecture 'lstm'; expected fvl or keras");
  EXPECT_FALSE(fs::exists(dir / "runs" / "l" / "last.pt"));
}

// --box-input position+velocity: in the run and its checkpoints (the CVAE's too), kept on a
// resume; --init from a checkpoint of the other box input, Conv1D and unknown names are refused;
// fvl eval reads the checkpoint's box input.
TEST(TrainCli, BoxVelocityInputIsPartOfTheRun) {
  TempDir dir("fvl-train-cli");
  write_track_store(dir / "store", store_tracks());
  const fs::path run = dir / "runs" / "x";
  const std::string common = " --past 4 --future 3 --stride 3 --batch 16 --seed 1 --hidden 8";
  auto r = run_cli("train --data " + q(dir / "store") + " --model x --box-input position+velocity --epochs 1 --out " +
                   q(run) + common);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("RNN-ED-X (hidden 8, box input position+velocity)"), std::string::npos) << r.output;
  EXPECT_EQ(read_checkpoint_header(run / "best.pt").at("model").at("box_input"), "position+velocity");
  EXPECT_EQ(load_model(run / "best.pt")->config().box_input, BoxInput::PositionVelocity);
  r = run_cli("train --resume --out " + q(run) + " --epochs 2");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(read_checkpoint_header(run / "last.pt").at("model").at("box_input"), "position+velocity");
  r = run_cli("eval --data " + q(dir / "store") + " --models constaccel,x --checkpoint x=" + q(run) + " --past 4 --future 3");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("RNN-ED-X "), std::string::npos) << r.output;

  r = run_cli("train --data " + q(dir / "store") + " --model cvae-x --box-input position+velocity --epochs 1 --out " +
              q(dir / "runs" / "cvae") + common);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(load_model(dir / "runs" / "cvae" / "best.pt")->config().box_input, BoxInput::PositionVelocity);

  // A position-only start for a velocity model: phi_X has another width.
  r = run_cli("train --data " + q(dir / "store") + " --model x --epochs 1 --out " + q(dir / "runs" / "p") + common);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  expect_refused("train --data " + q(dir / "store") + " --model x --box-input position+velocity --epochs 1 --init " +
                     q(dir / "runs" / "p") + " --out " + q(dir / "runs" / "pv") + common,
                 "checkpoint is RNN-ED-X hidden 8 past 4 future 3, but RNN-ED-X hidden 8 box input position+velocity "
                 "past 4 future 3 was asked");
  expect_refused("train --data " + q(dir / "store") + " --model conv1d --box-input position+velocity --epochs 1 --out " +
                     q(dir / "runs" / "c") + common,
                 "--box-input: an option of RNN-ED and its sampling models, not of Conv1D");
  expect_refused("train --data " + q(dir / "store") + " --model x --box-input speed --epochs 1 --out " + q(dir / "runs" / "s") +
                     common,
                 "--box-input: unknown box input 'speed'; expected position or position+velocity");
  EXPECT_FALSE(fs::exists(dir / "runs" / "s" / "last.pt"));
}

// --jitter: recorded in the run with its seed (--seed unless --jitter-seed) and --jitter-size as
// --jitter unless given; a resume keeps it and refuses another; bad values are exit status 2.
TEST(TrainCli, JitterIsPartOfTheRun) {
  TempDir dir("fvl-train-cli");
  write_track_store(dir / "store", store_tracks());
  const fs::path run = dir / "runs" / "x";
  const std::string common = " --past 4 --future 3 --stride 3 --batch 16 --seed 4 --hidden 8 --model x --data " + q(dir / "store");
  auto r = run_cli("train --epochs 1 --jitter 0.02 --jitter-outliers 0.05 --out " + q(run) + common);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("box jitter on the past boxes, fresh every epoch (the future boxes stay as they are): centre "
                          "0.02 and log size 0.02 of the box, 5% outlier frames x5, 100% of the windows, seed 4"),
            std::string::npos)
      << r.output;
  const nlohmann::json expected = {{"centre", 0.02}, {"size", 0.02}, {"outliers", 0.05}, {"outlier_scale", 5.0}, {"seed", 4}};
  EXPECT_EQ(nlohmann::json::parse(read_file(run / "config.json")).at("train").at("jitter"), expected);
  EXPECT_EQ(read_checkpoint_header(run / "last.pt").at("train").at("jitter"), expected);
  r = run_cli("train --resume --out " + q(run) + " --epochs 2");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(read_checkpoint_header(run / "last.pt").at("train").at("jitter"), expected);
  r = run_cli("train --resume --out " + q(run) + " --epochs 3 --jitter 0.03");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("trained with --jitter {\"centre\":0.02,"), std::string::npos) << r.output;

  // Its own seed and size; without --jitter the record is as before.
  r = run_cli("train --epochs 1 --jitter 0.01 --jitter-size 0.03 --jitter-seed 9 --out " + q(dir / "runs" / "own") + common);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json own = nlohmann::json::parse(read_file(dir / "runs" / "own" / "config.json")).at("train").at("jitter");
  EXPECT_EQ(own.at("size"), 0.03);
  EXPECT_EQ(own.at("seed"), 9);
  r = run_cli("train --epochs 1 --out " + q(dir / "runs" / "plain") + common);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_FALSE(nlohmann::json::parse(read_file(dir / "runs" / "plain" / "config.json")).at("train").contains("jitter"));
  EXPECT_EQ(r.output.find("box jitter"), std::string::npos) << r.output;

  for (const char* bad : {" --jitter -0.1", " --jitter 0.01 --jitter-outliers 1.5", " --jitter nan"}) {
    r = run_cli("train --epochs 1 --out " + q(dir / "runs" / "bad") + common + bad);
    EXPECT_EQ(r.exit_code, 2) << bad << r.output;
    EXPECT_NE(r.output.find("--jitter"), std::string::npos) << bad << r.output;
    EXPECT_FALSE(fs::exists(dir / "runs" / "bad" / "last.pt")) << bad;
  }
  r = run_cli("train --model ego --jitter 0.01 --data " + q(dir / "store") + " --out " + q(dir / "runs" / "ego"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("--jitter: not an option of --model ego"), std::string::npos) << r.output;
}

TEST(TrainCli, BadInputIsExitStatusTwoNamingThePlace) {
  TempDir dir("fvl-train-cli");
  write_track_store(dir / "store", store_tracks());
  auto r = run_cli("train --data " + q(dir / "nowhere") + " --model x --out " + q(dir / "run"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("nowhere: does not exist"), std::string::npos) << r.output;

  r = run_cli("train --data " + q(dir / "store") + " --model xoe --hidden 8 --out " + q(dir / "run") +
              " --past 4 --future 3");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("RNN-ED-XOE needs the flow feature O"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir / "run" / "last.pt"));

  r = run_cli("train --data " + q(dir / "store") + " --out " + q(dir / "run"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("--model: required"), std::string::npos) << r.output;

  r = run_cli("train --resume --out " + q(dir / "fresh"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("has no config.json"), std::string::npos) << r.output;

  test::write_text(dir / "notastore" / "readme.txt", "hello");
  r = run_cli("train --data " + q(dir / "notastore") + " --model x --out " + q(dir / "run"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("neither a track store"), std::string::npos) << r.output;
}


// --precision bf16: the run records it, a resume keeps it (another precision is refused), and
// fvl eval --precision-diff says how far bf16 inference of the checkpoint moves its boxes.
TEST(TrainCli, Bf16RunRecordsItsPrecisionAndEvalMeasuresTheDifference) {
  TempDir dir("fvl-train-cli");
  write_track_store(dir / "store", store_tracks());
  const fs::path run = dir / "runs" / "x";
  auto r = run_cli("train --data " + q(dir / "store") + " --model x --hidden 8 --epochs 2 --precision bf16 --out " +
                   q(run) + " --past 4 --future 3 --stride 3 --batch 16 --seed 1");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const bool bf16 = kernels::bf16_supported();
  EXPECT_NE(r.output.find(bf16 ? "bf16 (AVX512-BF16 kernels, fp32 accumulation)" : "bf16 asked, fp32 kernels run"),
            std::string::npos)
      << r.output;
  EXPECT_EQ(nlohmann::json::parse(read_file(run / "config.json")).at("train").at("precision"), "bf16");
  r = run_cli("train --resume --out " + q(run) + " --epochs 3 --precision fp32");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("trained with --precision bf16, but fp32 was asked"), std::string::npos) << r.output;

  const fs::path json = dir / "eval.json";
  r = run_cli("eval --data " + q(dir / "store") + " --past 4 --future 3 --models linear,x --checkpoint x=" + q(run) +
              " --precision-diff --json " + q(json));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("bf16 against fp32 inference of the same checkpoints"), std::string::npos) << r.output;
  const nlohmann::json d = nlohmann::json::parse(read_file(json)).at("precision_difference");
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(d[0].at("model"), "RNN-ED-X");
  EXPECT_EQ(d[0].at("bf16_ran"), bf16);
  const double max_px = d[0].at("max_px").get<double>();
  EXPECT_GE(max_px, d[0].at("mean_px").get<double>());
  if (bf16) {
    EXPECT_GT(max_px, 0.0);  // bf16 ran: the boxes moved, by little
  } else {
    EXPECT_EQ(max_px, 0.0);
  }
  EXPECT_LT(max_px, 5.0);
}

// A sampling model's futures get their spread after training: chosen on the held-out videos
// (auto), or as given; written into best.pt, which then samples with it.
TEST(TrainCli, SamplingRunGetsTheSpreadOfItsFutures) {
  TempDir dir("fvl-train-cli");
  write_track_store(dir / "store", store_tracks());
  const std::string common = "train --data " + q(dir / "store") +
                             " --model cvae-x --hidden 8 --latent 4 --epochs 2 --past 4 --future 3 --stride 3 --batch 16 "
                             "--seed 1 --val-fraction 0.3 --out ";
  auto r = run_cli(common + q(dir / "auto"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("spread of the futures about the best guess"), std::string::npos) << r.output;
  const auto header = read_checkpoint_header(dir / "auto" / "best.pt");
  const auto& c = header.at("calibration");
  EXPECT_EQ(c.at("level"), 0.9);
  EXPECT_GT(c.at("windows").get<int>(), 0);
  EXPECT_EQ(header.at("model").value("spread", 1.0), c.at("spread").get<double>());
  EXPECT_NE(c.at("spread").get<double>(), 1.0);  // untrained futures are not calibrated by chance
  // The loaded model samples with it.
  const auto p = load_predictor(dir / "auto" / "best.pt", "cvae-x");
  EXPECT_EQ(dynamic_cast<const LearnedPredictor&>(*p).model()->config().cvae.spread, c.at("spread").get<double>());

  r = run_cli(common + q(dir / "given") + " --spread 1.5");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("1.5 (given)"), std::string::npos) << r.output;
  EXPECT_EQ(read_checkpoint_header(dir / "given" / "best.pt").at("model").at("spread"), 1.5);

  r = run_cli(common + q(dir / "bad") + " --spread wide");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("--spread"), std::string::npos) << r.output;
  r = run_cli("train --data " + q(dir / "store") + " --model x --hidden 8 --epochs 1 --past 4 --future 3 --spread 2 --out " +
              q(dir / "x"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("--spread"), std::string::npos) << r.output;
}

}  // namespace
}  // namespace fvl

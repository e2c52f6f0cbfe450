// fvl demo end to end at toy sizes: every stage runs (simulate, extract from rendered frames,
// five trainings and the ego-motion predictor per training seed, eval with pictures, predict), and a
// second run skips what is done.
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <map>
#include <sstream>
#include <thread>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "fvl/core/io.hpp"
#include "support/test_support.hpp"

namespace fs = std::filesystem;
using fvl::test::run_cli;

TEST(Demo, RunsEveryStageThenSkipsThem) {
  fvl::test::TempDir dir;
  const std::string out = (dir / "demo").string();
  const std::string cmd =
      fmt::format("demo --out {} --videos 3 --train-videos 4 --min-seconds 6 --max-seconds 6 --epochs 1 --hidden 8 "
                  "--seeds 2 --jobs 2",
                  out);
  auto r = run_cli("--quiet " + cmd);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::vector<std::string> stages{"simulate", "extract", "simulate-train", "eval", "predict"};
  for (const char* m : {"conv1d", "x", "xe", "xo", "xoe"})
    for (int seed : {1, 2}) stages.push_back(fmt::format("train-{}-seed{}", m, seed));
  for (int seed : {1, 2}) stages.push_back(fmt::format("ego-seed{}", seed));
  for (const auto& stage : stages)
    EXPECT_TRUE(fs::exists(dir / "demo" / ".stages" / (stage + ".done"))) << stage;
  // Table II with all seven rows, from the extracted test videos.
  std::ifstream in(dir / "demo" / "eval.json");
  ASSERT_TRUE(in);
  const auto table = nlohmann::json::parse(in);
  EXPECT_NE(r.output.find("RNN-ED-XOE"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("ConstAccel"), std::string::npos) << r.output;
  EXPECT_NE(table.dump().find("Conv1D"), std::string::npos);
  // Learned rows of two training runs each, compared with RNN-ED-X; the online drift measured.
  EXPECT_EQ(table.at("rows").at(6).at("runs"), 2) << table.dump();
  EXPECT_FALSE(table.at("comparisons").empty());
  EXPECT_EQ(table.at("online_drift").size(), 12u);  // X, XE, XO, XOE, CVAE-X, CVAE-XOE, two runs each
  // The -E models also with predicted and no E (Table II's pred-E and no-E rows), and the ego
  // predictors' own table against constant velocity.
  EXPECT_EQ(table.at("ego_sources"), (std::vector<std::string>{"planned", "predicted", "none"})) << table.dump();
  EXPECT_NE(table.dump().find("pred-E"), std::string::npos) << table.dump();
  EXPECT_NE(table.at("ego_motion").dump().find("ConstVel"), std::string::npos) << table.at("ego_motion").dump();
  EXPECT_FALSE(fs::is_empty(dir / "demo" / "plots"));
  // The models learned from the further, unrendered videos' true features; the table is on the
  // extracted test videos.
  std::ifstream config(dir / "demo" / "runs" / "seed1" / "x" / "config.json");
  ASSERT_TRUE(config);
  const auto run = nlohmann::json::parse(config);
  EXPECT_EQ(fs::path(run.at("data").get<std::string>()), fs::absolute(dir / "demo" / "sim-train" / "store"));
  EXPECT_EQ(table.at("dataset").get<std::string>().find("sim-train"), std::string::npos) << table.at("dataset");
  bool drew = false;
  for (const auto& e : fs::recursive_directory_iterator(dir / "demo" / "predictions"))
    drew = drew || e.path().extension() == ".png";
  EXPECT_TRUE(drew);
  // Trainings side by side by default (one per core), each writing its own log.
  if (std::thread::hardware_concurrency() > 1) {
    std::ifstream log(dir / "demo" / "logs" / "train-xoe-seed2.log");
    ASSERT_TRUE(log);
    std::stringstream text;
    text << log.rdbuf();
    EXPECT_NE(text.str().find("best epoch"), std::string::npos) << text.str();
    // The largest models start first (CVAE-XOE holds RNN-ED-X's layers and more), the small ego
    // predictors last, in the same pool.
    const auto started = [&r](const std::string& stage) { return r.output.find("] " + stage + ": "); };
    ASSERT_NE(started("train-x-seed1"), std::string::npos) << r.output;
    ASSERT_NE(started("ego-seed1"), std::string::npos) << r.output;
    EXPECT_LT(started("train-cvae-xoe-seed1"), started("train-x-seed1")) << r.output;
    EXPECT_LT(started("train-x-seed2"), started("ego-seed1")) << r.output;
    EXPECT_TRUE(fs::exists(dir / "demo" / "logs" / "ego-seed2.log"));
  }

  // A re-run lists each stage's time from its stamp, the earlier runs' included.
  const fs::path stamp = dir / "demo" / ".stages" / "simulate.done";
  std::string command;
  {
    std::ifstream s(stamp);
    ASSERT_TRUE(std::getline(s, command));
  }
  fvl::write_file_atomic(stamp, command + "\n3725.0 s\n");
  r = run_cli("--quiet " + cmd);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("simulate: done in an earlier run, skipped"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("predict: done in an earlier run, skipped"), std::string::npos) << r.output;
  const auto times = r.output.find("Running time per stage");
  ASSERT_NE(times, std::string::npos) << r.output;
  EXPECT_NE(r.output.find("  simulate                     1h02m\n", times), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("  train-xoe-seed2 ", times), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("wall clock ", times), std::string::npos) << "nothing trained in this run: " << r.output;

  r = run_cli(fmt::format("--quiet demo --out {} --min-seconds 5 --max-seconds 4", out));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("--max-seconds"), std::string::npos) << r.output;
}

// The paper-sized run's evaluation measures the CVAEs' densities on 1,000 of its test windows (the
// KDE's futures on all 34,456 would take hours); the quick run passes fvl eval's default. --models
// chooses the learned models.
TEST(Demo, FullRunBoundsTheKdeWindowsAndModelsAreChosen) {
  fvl::test::TempDir dir;
  auto r = run_cli(fmt::format("demo --full --dry-run --out {}", (dir / "full").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto eval = r.output.find("fvl eval --data");
  ASSERT_NE(eval, std::string::npos) << r.output;
  const std::string line = r.output.substr(eval, r.output.find('\n', eval) - eval);
  EXPECT_NE(line.find("--kde-windows 1000"), std::string::npos) << line;
  r = run_cli(fmt::format("demo --full --kde-windows 250 --dry-run --out {}", (dir / "full").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("--kde-windows 250"), std::string::npos) << r.output;
  r = run_cli(fmt::format("demo --dry-run --out {}", (dir / "quick").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(r.output.find("--kde-windows"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir / "full"));  // a dry run writes nothing

  // Only the models asked for (--models): X and Conv1D train and are shown with the baselines;
  // without a model that reads E, no ego predictor and no E sources; predict draws Conv1D.
  r = run_cli(fmt::format("demo --dry-run --seeds 1 --models x,conv1d --out {}", (dir / "two").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("--model x "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("--model conv1d "), std::string::npos) << r.output;
  for (const char* absent : {"--model xoe ", "--model cvae-x ", "--model ego ", "--ego planned"})
    EXPECT_EQ(r.output.find(absent), std::string::npos) << absent << "\n" << r.output;
  EXPECT_NE(r.output.find("--models linear,constaccel,cvscale,conv1d,x --checkpoints"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("--compare x "), std::string::npos) << r.output;
  // The paper's five: the ego predictor for the -E rows, each model against RNN-ED-X.
  r = run_cli(fmt::format("demo --dry-run --seeds 1 --models xoe,conv1d,x,xe,xo --out {}", (dir / "five").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("--models linear,constaccel,cvscale,conv1d,x,xe,xo,xoe --checkpoints"), std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("--model ego "), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("cvae"), std::string::npos) << r.output;
  // Without X the comparison is with the first learned model.
  r = run_cli(fmt::format("demo --dry-run --seeds 1 --models xo,xe --out {}", (dir / "no-x").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("--compare xe "), std::string::npos) << r.output;
  r = run_cli(fmt::format("demo --dry-run --models x,bogus --out {}", (dir / "bad").string()));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("--models: 'bogus' is not a learned model"), std::string::npos) << r.output;
  r = run_cli(fmt::format("demo --dry-run --models ego --out {}", (dir / "bad").string()));
  EXPECT_EQ(r.exit_code, 2) << r.output;
}

// JPEG frames, bf16 products and one training at a time; then a stage stopped half-way continues
// where it was instead of starting over.
TEST(Demo, JpegFramesBf16AndAnInterruptedStageContinues) {
  fvl::test::TempDir dir;
  const fs::path out = dir / "demo";
  const std::string cmd =
      fmt::format("--quiet demo --out {} --videos 2 --train-videos 3 --min-seconds 6 --max-seconds 6 --epochs 1 "
                  "--hidden 8 --seeds 1 --jobs 2 --jpeg 80 --precision bf16 --train-jobs 1",
                  out.string());
  auto r = run_cli(cmd);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  int jpg = 0, png = 0;
  for (const auto& e : fs::recursive_directory_iterator(out / "sim" / "videos")) {
    jpg += e.path().extension() == ".jpg";
    png += e.path().extension() == ".png";
  }
  EXPECT_GT(jpg, 100);  // 2 videos of 6 s at 10 frames/s
  EXPECT_EQ(png, 0);
  const auto run = nlohmann::json::parse(fvl::read_file(out / "runs" / "seed1" / "xoe" / "config.json"));
  EXPECT_EQ(run.at("train").value("precision", "fp32"), "bf16") << run.dump();
  EXPECT_NE(fvl::read_file(out / ".stages" / "eval.done").find("--precision bf16"), std::string::npos);
  EXPECT_NE(fvl::read_file(out / ".stages" / "simulate.done").find("--jpeg 80"), std::string::npos);
  EXPECT_FALSE(fs::exists(out / "logs"));  // one at a time: their output was ours

  // simulate-train stopped after 100 s with its store kept: the same command continues it (the
  // videos it finished are skipped) and counts those seconds in; the stages after it run again.
  const fs::path done = out / ".stages" / "simulate-train.done";
  const std::string command = fvl::read_file(done).substr(0, fvl::read_file(done).find('\n'));
  fs::remove(done);
  fvl::write_file_atomic(out / ".stages" / "simulate-train.started", command + "\n100.0\n");
  r = run_cli(cmd);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("simulate: done in an earlier run, skipped"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("continuing the run of this stage that stopped after"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("3 already done by an earlier run"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out / ".stages" / "simulate-train.started"));
  EXPECT_GE(std::stod(fvl::read_file(done).substr(command.size() + 1)), 100.0);
  EXPECT_TRUE(fs::exists(out / ".stages" / "predict.done"));

  // Another command for a started stage: its folder is emptied and the stage starts over.
  fs::remove(done);
  fvl::write_file_atomic(out / ".stages" / "simulate-train.started", "fvl simulate --other\n5.0\n");
  r = run_cli(cmd);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(r.output.find("continuing the run"), std::string::npos) << r.output;
  EXPECT_LT(std::stod(fvl::read_file(done).substr(command.size() + 1)), 100.0);

  // A second training seed trains only the new runs; the table is made again, over both.
  std::string two_seeds = cmd;
  two_seeds.replace(two_seeds.find("--seeds 1"), 9, "--seeds 2");
  r = run_cli(two_seeds);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("train-xoe-seed1: done in an earlier run, skipped"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("ego-seed1: done in an earlier run, skipped"), std::string::npos) << r.output;
  EXPECT_TRUE(fs::exists(out / ".stages" / "train-xoe-seed2.done"));
  EXPECT_NE(fvl::read_file(out / ".stages" / "eval.done").find("seed2"), std::string::npos);

  // A training killed between its epochs (a crash, the machine going down) continues from its
  // last.pt when the demo runs again, its seconds counted in, its log added to; side by side, the
  // training beside it finishes.
  std::string two_epochs = cmd;
  two_epochs.replace(two_epochs.find("--epochs 1"), 10, "--epochs 2");
  two_epochs.replace(two_epochs.find("--train-jobs 1"), 14, "--train-jobs 2");
  r = fvl::test::run_shell("FVL_KILL_AT='commit last.pt:2' " + fvl::test::quoted(fvl::test::cli_path()) + " " +
                           two_epochs);
  ASSERT_NE(r.exit_code, 0) << r.output;
  // Each of the two trainings running side by side was killed at its second epoch's last.pt.
  std::map<std::string, double> stopped;  // stage -> the seconds its stamp kept
  for (const auto& e : fs::directory_iterator(out / ".stages"))
    if (e.path().extension() == ".started") {
      const std::string text = fvl::read_file(e.path());
      stopped[e.path().stem().string()] = std::stod(text.substr(text.find('\n') + 1));
    }
  ASSERT_EQ(stopped.size(), 2u) << r.output;
  r = run_cli(two_epochs);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("continuing the run of this stage that stopped after"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("--resume"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("wall clock                   "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("for the trainings that ran in this run, 2 side by side"), std::string::npos) << r.output;
  for (const auto& [stage, before] : stopped) {
    ASSERT_EQ(stage.rfind("train-", 0), 0u) << stage;
    EXPECT_GT(before, 0.0) << stage;
    const std::string log = fvl::read_file(out / "logs" / (stage + ".log"));
    EXPECT_NE(log.find("epoch 1/2"), std::string::npos) << log;  // before the kill
    EXPECT_NE(log.find("resumed after epoch 1"), std::string::npos) << log;
    const std::string model = stage.substr(6, stage.rfind("-seed") - 6);
    const std::string curve = fvl::read_file(out / "runs" / "seed1" / model / "loss.csv");
    EXPECT_EQ(std::count(curve.begin(), curve.end(), '\n'), 3) << curve;  // header and two epochs
    const std::string finished = fvl::read_file(out / ".stages" / (stage + ".done"));
    EXPECT_GE(std::stod(finished.substr(finished.find('\n') + 1)), before) << finished;
    EXPECT_FALSE(fs::exists(out / ".stages" / (stage + ".started")));
  }
}

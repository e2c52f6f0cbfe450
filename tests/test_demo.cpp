// fvl demo end to end at toy sizes: every stage runs (simulate, extract from rendered frames,
// five trainings and the ego-motion predictor per training seed, eval with pictures, predict), and a
// second run skips what is done.
#include <gtest/gtest.h>

#include <fstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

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

  r = run_cli("--quiet " + cmd);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("simulate: done in an earlier run, skipped"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("predict: done in an earlier run, skipped"), std::string::npos) << r.output;

  r = run_cli(fmt::format("--quiet demo --out {} --min-seconds 5 --max-seconds 4", out));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("--max-seconds"), std::string::npos) << r.output;
}

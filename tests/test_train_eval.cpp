// `fvl eval --checkpoints DIR` / `--checkpoint NAME=PATH`: learned rows of Table II loaded from
// training run folders, with the refusals (another model, another hidden size or window, no run).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "fvl/data/store.hpp"
#include "fvl/models/checkpoint.hpp"
#include "fvl/models/checkpoint_file.hpp"
#include "support/test_support.hpp"
#include "train_fixtures.hpp"

namespace fvl {
namespace {
namespace fs = std::filesystem;
using test::run_cli;
using test::TempDir;

std::string q(const fs::path& p) { return test::quoted(p); }

constexpr int kPast = 4, kFuture = 3;
const std::string kWindow = " --past 4 --future 3";

TrackSet store_tracks() {
  TrackSet set = test::generated_tracks(3, 3, 30, 7, Split::Train, "train");
  const TrackSet t = test::generated_tracks(2, 3, 30, 8, Split::Test, "test");
  set.videos.insert(set.videos.end(), t.videos.begin(), t.videos.end());
  set.tracks.insert(set.tracks.end(), t.tracks.begin(), t.tracks.end());
  return set;
}

// A run folder's best.pt holding a real (untrained, seeded) model.
void write_run(const fs::path& dir, const std::string& model, int hidden, int past = kPast, int future = kFuture) {
  torch::manual_seed(3);
  const auto m = make_model(ModelConfig::from_cli_name(model, hidden, past, future));
  m->eval();
  nlohmann::json header = {{"epoch", 1}};
    fs::create_directories(dir);
  write_checkpoint(best_checkpoint(dir), header, *m);
}

nlohmann::json read_json(const fs::path& p) {
  std::ifstream in(p);
  return nlohmann::json::parse(in);
}

struct Fixture {
  TempDir dir{"fvl-train-eval"};
  Fixture() { write_track_store(dir / "store", store_tracks()); }
  std::string eval(const std::string& args) const { return "eval --data " + q(dir / "store") + kWindow + " " + args; }
};

TEST(TrainEval, LearnedRowsEqualTheLoadedPredictorOnTheTestWindows) {
  Fixture f;
  write_run(f.dir / "runs" / "x", "x", 8);
  const fs::path out = f.dir / "eval.json";
  auto r = run_cli(f.eval("--models linear,constaccel,x --checkpoints " + q(f.dir / "runs") + " --json " + q(out)));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("RNN-ED-X"), std::string::npos) << r.output;
  const nlohmann::json j = read_json(out);
  ASSERT_EQ(j["rows"].size(), 3u);
  EXPECT_EQ(j["rows"][0]["model"], "Linear");
  EXPECT_EQ(j["rows"][1]["model"], "ConstAccel");
  EXPECT_EQ(j["rows"][2]["model"], "RNN-ED-X");

  // The same test windows, predicted here with the run's predictor; FDE / ADE by hand.
  const TrackSet test_set = store_tracks().subset(Split::Test);
  const WindowSpec spec{kPast, kFuture, 1};
  const auto windows = make_windows(test_set.tracks, spec);
  const WindowBatch batch = make_batch(test_set.tracks, windows, spec);
  const torch::Tensor y = load_predictor(f.dir / "runs" / "x", "x")->predict(batch, kFuture).to(torch::kDouble);
  const torch::Tensor de =
      (y.slice(2, 0, 2) - batch.future_boxes.to(torch::kDouble).slice(2, 0, 2)).norm(2, /*dim=*/2);  // [B, delta]
  ASSERT_EQ(j["windows"].get<std::int64_t>(), batch.size());
  const double fde = de.select(1, kFuture - 1).mean().item<double>(), ade = de.mean().item<double>();
  EXPECT_NEAR(j["rows"][2]["all"]["fde"].get<double>(), fde, 1e-4 * fde);
  EXPECT_NEAR(j["rows"][2]["all"]["ade"].get<double>(), ade, 1e-4 * ade);
  // An untrained model is far from the baselines: the row is really the checkpoint's.
  EXPECT_NE(j["rows"][2]["all"]["fde"], j["rows"][0]["all"]["fde"]);

  // --checkpoint NAME=PATH names the run explicitly (a folder elsewhere, or the file itself).
  fs::create_directories(f.dir / "elsewhere");
  fs::copy_file(f.dir / "runs" / "x" / "best.pt", f.dir / "elsewhere" / "my-x.pt");
  const fs::path out2 = f.dir / "eval2.json";
  r = run_cli(f.eval("--models x --checkpoint x=" + q(f.dir / "elsewhere" / "my-x.pt") + " --json " + q(out2)));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(read_json(out2)["rows"][0]["all"], j["rows"][2]["all"]);
}

TEST(TrainEval, SeveralRunsPerModelGiveMeanStdComparisonsAndOnlineDrift) {
  Fixture f;
  // Two "seeds" of RNN-ED-X (different weights), one of XE.
  for (int seed : {1, 2}) {
    torch::manual_seed(seed);
    const auto m = make_model(ModelConfig::from_cli_name("x", 8, kPast, kFuture));
    nlohmann::json header = {{"epoch", 1}};
        const fs::path dir = f.dir / fmt::format("seed{}", seed) / "x";
    fs::create_directories(dir);
    write_checkpoint(best_checkpoint(dir), header, *m);
  }
  const fs::path out = f.dir / "eval.json";
  const std::string sets = q(f.dir / "seed1") + "," + q(f.dir / "seed2");
  auto r = run_cli(f.eval("--models constaccel,x --checkpoints " + sets + " --compare constaccel --online-drift --json " +
                          q(out)));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("RNN-ED-X (x2)"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("±"), std::string::npos) << r.output;
  const nlohmann::json j = read_json(out);
  ASSERT_EQ(j["rows"][1]["runs"], 2);
  const double a = j["rows"][1]["per_run"][0]["all"]["fde"], b = j["rows"][1]["per_run"][1]["all"]["fde"];
  EXPECT_NE(a, b);
  EXPECT_NEAR(j["rows"][1]["all"]["fde"].get<double>(), (a + b) / 2, 1e-9);
  EXPECT_NEAR(j["rows"][1]["std"]["all"]["fde"].get<double>(), std::abs(a - b) / std::sqrt(2.0), 1e-9);
  // RNN-ED-X against ConstAccel on all, easy and challenging windows, each with an interval.
  ASSERT_EQ(j["comparisons"].size(), 3u);
  EXPECT_EQ(j["comparisons"][0]["model"], "RNN-ED-X");
  EXPECT_EQ(j["comparisons"][0]["reference"], "ConstAccel");
  const double lo = j["comparisons"][0]["ci95"][0], hi = j["comparisons"][0]["ci95"][1];
  EXPECT_LE(lo, j["comparisons"][0]["fde_difference"].get<double>());
  EXPECT_GE(hi, j["comparisons"][0]["fde_difference"].get<double>());
  // The online drift: one line per run of RNN-ED-X; the window mode is the offline model.
  ASSERT_EQ(j["online_drift"].size(), 2u);
  EXPECT_GT(j["online_drift"][0]["predictions"].get<int>(), 0);
  EXPECT_NE(r.output.find("Streaming"), std::string::npos) << r.output;
  // --compare names a model of --models.
  r = run_cli(f.eval("--models constaccel,x --checkpoints " + sets + " --compare xo"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("--compare"), std::string::npos) << r.output;
}

TEST(TrainEval, AFolderHoldingAnotherModelIsAnErrorNamingTheFile) {
  Fixture f;
  write_run(f.dir / "runs" / "x", "xo", 8);  // mislabelled: an RNN-ED-XO in the x folder
  write_run(f.dir / "runs" / "xe", "xe", 8);
  write_run(f.dir / "other" / "xe", "xe", 8, 5, 3);
  const std::string file = (f.dir / "runs" / "x" / "best.pt").string();

  auto r = run_cli(f.eval("--models linear,x --checkpoints " + q(f.dir / "runs")));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find(file + ": checkpoint is RNN-ED-XO hidden 8 past 4 future 3, but --models x was asked"),
            std::string::npos)
      << r.output;

  // Another hidden size than --hidden asks for.
  r = run_cli(f.eval("--models xe --hidden 16 --checkpoints " + q(f.dir / "runs")));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find((f.dir / "runs" / "xe" / "best.pt").string() +
                          ": checkpoint is RNN-ED-XE hidden 8 past 4 future 3, but --hidden 16 was asked"),
            std::string::npos)
      << r.output;

  // Trained on other windows than the evaluation's.
  r = run_cli(f.eval("--models xe --checkpoints " + q(f.dir / "other")));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find((f.dir / "other" / "xe" / "best.pt").string() +
                          ": checkpoint was trained on past 5 future 3, but the evaluation (--past, --future) uses past 4 "
                          "future 3"),
            std::string::npos)
      << r.output;
}

TEST(TrainEval, AMissingCheckpointIsAnErrorListingTheFolder) {
  Fixture f;
  write_run(f.dir / "runs" / "x", "x", 8);
  fs::create_directories(f.dir / "runs" / "unfinished");
  const std::string runs = (f.dir / "runs").string();

  auto r = run_cli(f.eval("--models x,xoe --checkpoints " + q(f.dir / "runs")));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find(runs + ": no checkpoint for --models xoe: expected the run folder " + runs + "/xoe/best.pt"),
            std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("the folder holds: unfinished (no best.pt), x (RNN-ED-X hidden 8 past 4 future 3)"),
            std::string::npos)
      << r.output;

  r = run_cli(f.eval("--models linear,x"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("x is a learned model: give --checkpoints DIR"), std::string::npos) << r.output;

  r = run_cli(f.eval("--models x --checkpoints " + q(f.dir / "nowhere")));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("nowhere: no such folder (--checkpoints)"), std::string::npos) << r.output;

  r = run_cli(f.eval("--models x --checkpoint x=" + q(f.dir / "nowhere.pt")));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("nowhere.pt: no such checkpoint or training run folder"), std::string::npos) << r.output;

  r = run_cli(f.eval("--models x --checkpoint " + q(f.dir / "runs" / "x")));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("is not NAME=PATH"), std::string::npos) << r.output;

  r = run_cli(f.eval("--models x --checkpoint xo=" + q(f.dir / "runs" / "x")));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("'xo' is not in --models"), std::string::npos) << r.output;
}

}  // namespace
}  // namespace fvl

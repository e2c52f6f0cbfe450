// No work lost to a crash, a kill, a signal or a full disk: `fvl simulate`, `fvl extract` and
// `fvl train` run as child processes, killed with SIGKILL at chosen points (FVL_KILL_AT, core/stop.hpp:
// mid-video, mid-epoch, between a checkpoint's temporary and its rename) and at a random moment,
// then run again; the end result must equal an uninterrupted run's, file for file. Also: SIGINT and
// SIGTERM stop cleanly, writes that fail (a file-size limit) name the file and keep the previous
// store or checkpoint, and a second process on the same output folder is refused.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <random>
#include <regex>
#include <set>
#include <sstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "fvl/core/io.hpp"
#include "fvl/core/lock.hpp"
#include "fvl/data/store.hpp"
#include "fvl/models/checkpoint.hpp"
#include "fvl/models/checkpoint_file.hpp"
#include "support/test_support.hpp"
#include "train_fixtures.hpp"

namespace fvl {
namespace {
namespace fs = std::filesystem;
using test::CliProcess;
using test::TempDir;

// ---------------------------------------------------------------------------------------------
// Folder comparison

// Relative path -> bytes of every file under `dir`, without the lock file.
std::map<std::string, std::string> files_of(const fs::path& dir, const std::set<std::string>& skip = {}) {
  std::map<std::string, std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (!e.is_regular_file()) continue;
    const std::string rel = fs::relative(e.path(), dir).string();
    if (e.path().filename().string().starts_with(".fvl-lock") || skip.count(rel)) continue;
    out[rel] = read_file(e.path());
  }
  return out;
}

// What a killed run may leave: temporaries (core/io.hpp) and the simulator's staging folders.
std::vector<std::string> leftovers(const fs::path& dir) {
  std::vector<std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    if (name.starts_with(".fvl-tmp-") || name.starts_with(".staging-") || name.find(".staging-") != std::string::npos)
      out.push_back(fs::relative(e.path(), dir).string());
  }
  return out;
}

void expect_same_files(const fs::path& expected, const fs::path& actual, const std::set<std::string>& skip = {}) {
  const auto a = files_of(expected, skip), b = files_of(actual, skip);
  std::vector<std::string> only_a, only_b, differ;
  for (const auto& [k, v] : a) {
    const auto it = b.find(k);
    if (it == b.end()) only_a.push_back(k);
    else if (it->second != v) differ.push_back(k);
  }
  for (const auto& [k, v] : b)
    if (!a.count(k)) only_b.push_back(k);
  auto list = [](const std::vector<std::string>& v) {
    std::string s;
    for (std::size_t i = 0; i < v.size() && i < 8; ++i) s += " " + v[i];
    return s + (v.size() > 8 ? " ..." : "");
  };
  EXPECT_TRUE(only_a.empty()) << "missing after the resumed run:" << list(only_a);
  EXPECT_TRUE(only_b.empty()) << "extra after the resumed run:" << list(only_b);
  EXPECT_TRUE(differ.empty()) << "different from the uninterrupted run:" << list(differ);
  EXPECT_GT(a.size(), 0u);
}

// The track files a store lists, with their modification times.
std::map<std::string, fs::file_time_type> track_file_times(const fs::path& store) {
  std::map<std::string, fs::file_time_type> out;
  if (!fs::exists(store / "store.json")) return out;
  const nlohmann::json meta = nlohmann::json::parse(read_file(store / "store.json"));
  for (const auto& t : meta.at("tracks")) {
    const std::string file = t.at("file").get<std::string>();
    out[file] = fs::last_write_time(store / file);
  }
  return out;
}

std::string json_videos(const fs::path& meta) { return nlohmann::json::parse(read_file(meta)).at("videos").dump(); }

// Runs `args` to completion; the exit status, the log on failure.
int run_to_end(const std::vector<std::string>& args, const fs::path& log, const CliProcess::Options& o = {}) {
  CliProcess p(args, log, o);
  const int rc = p.wait();
  if (rc != 0) ADD_FAILURE() << "exit " << rc << " of fvl";
  return rc;
}

std::string log_of(const fs::path& log) { return read_file(log); }

// ---------------------------------------------------------------------------------------------
// Fixtures: a small rendered simulation (3 videos of 4 s at 10 fps, 320 x 160).

std::vector<std::string> simulate_args(const fs::path& out, int videos = 3) {
  return {"--quiet", "simulate", "--videos", std::to_string(videos), "--seed", "5", "--width", "320", "--height",
          "160", "--min-seconds", "4", "--max-seconds", "4", "--min-box-height", "8", "--traffic", "2", "--jobs", "1",
          "--no-stats", "--out", out.string()};
}

// One uninterrupted simulation, shared by the tests (its videos are also the extractor's input).
const fs::path& reference_simulation() {
  static TempDir dir("fvl-reliability-sim");
  static const bool done = [] {
    return run_to_end(simulate_args(dir / "sim"), dir / "sim.log") == 0;
  }();
  EXPECT_TRUE(done) << log_of(dir / "sim.log");
  static const fs::path out = dir / "sim";
  return out;
}

std::vector<std::string> extract_args(const fs::path& videos, const fs::path& out) {
  return {"--quiet", "extract", "--videos", videos.string(), "--ego", "odometry", "--jobs", "1", "--out", out.string()};
}

const fs::path& reference_extraction() {
  static TempDir dir("fvl-reliability-extract");
  static const bool done = [] {
    return run_to_end(extract_args(reference_simulation() / "videos", dir / "store"), dir / "extract.log") == 0;
  }();
  EXPECT_TRUE(done) << log_of(dir / "extract.log");
  static const fs::path out = dir / "store";
  return out;
}

// A generated store and a tiny RNN-ED-X: 9 steps of 16 windows an epoch.
const fs::path& train_store() {
  static TempDir dir("fvl-reliability-train");
  static const bool done = [] {
    TrackSet set = test::generated_tracks(6, 3, 30, 7, Split::Train, "train");
    const TrackSet t = test::generated_tracks(2, 3, 30, 8, Split::Test, "test");
    set.videos.insert(set.videos.end(), t.videos.begin(), t.videos.end());
    set.tracks.insert(set.tracks.end(), t.tracks.begin(), t.tracks.end());
    write_track_store(dir / "store", set);
    return true;
  }();
  EXPECT_TRUE(done);
  static const fs::path out = dir / "store";
  return out;
}

std::vector<std::string> train_args(const fs::path& out, int epochs, bool resume = false) {
  if (resume)
    return {"--quiet", "--threads", "1", "train", "--resume", "--epochs", std::to_string(epochs), "--out", out.string()};
  return {"--quiet", "--threads", "1", "train", "--data", train_store().string(), "--model", "x", "--hidden", "8", "--epochs",
          std::to_string(epochs), "--past", "4", "--future", "3", "--stride", "3", "--batch", "16", "--seed", "1",
          "--out", out.string()};
}

// A store of simulated drives (no frames: the tracks and the camera car's poses), for the
// ego-motion predictor: 4 steps of 16 samples an epoch.
const fs::path& ego_store() {
  static TempDir dir("fvl-reliability-ego");
  static const bool done = [] {
    return run_to_end({"--quiet", "simulate", "--videos", "5", "--seed", "3", "--min-seconds", "4", "--max-seconds",
                       "4", "--no-render", "--no-stats", "--jobs", "1", "--out", (dir / "sim").string()},
                      dir / "sim.log") == 0;
  }();
  EXPECT_TRUE(done) << log_of(dir / "sim.log");
  static const fs::path out = dir / "sim" / "store";
  return out;
}

// The ego-motion predictor through the same loop as the box models.
std::vector<std::string> ego_train_args(const fs::path& out, int epochs, bool resume = false) {
  if (resume)
    return {"--quiet", "--threads", "1", "train", "--resume", "--epochs", std::to_string(epochs), "--out", out.string()};
  return {"--quiet", "--threads", "1", "train", "--data", ego_store().string(), "--model", "ego", "--hidden", "8",
          "--epochs", std::to_string(epochs), "--batch", "16", "--seed", "1", "--out", out.string()};
}

const fs::path& reference_ego_training() {
  static TempDir dir("fvl-reliability-ego-ref");
  static const bool done = [] { return run_to_end(ego_train_args(dir / "run", 4), dir / "train.log") == 0; }();
  EXPECT_TRUE(done) << log_of(dir / "train.log");
  static const fs::path out = dir / "run";
  return out;
}

const fs::path& reference_training() {
  static TempDir dir("fvl-reliability-train-ref");
  static const bool done = [] { return run_to_end(train_args(dir / "run", 4), dir / "train.log") == 0; }();
  EXPECT_TRUE(done) << log_of(dir / "train.log");
  static const fs::path out = dir / "run";
  return out;
}

// loss.csv without its seconds column (time is not part of the result).
std::string loss_curve(const fs::path& run) {
  std::istringstream in(read_file(run / "loss.csv"));
  std::string line, out;
  while (std::getline(in, line)) out += line.substr(0, line.rfind(',')) + "\n";
  return out;
}

void expect_same_weights(const fs::path& a, const fs::path& b) {
  const CheckpointFile x = read_checkpoint(a), y = read_checkpoint(b);
  ASSERT_EQ(x.parameters.size(), y.parameters.size());
  for (std::size_t i = 0; i < x.parameters.size(); ++i) {
    EXPECT_EQ(x.parameters[i].first, y.parameters[i].first);
    EXPECT_TRUE(torch::equal(x.parameters[i].second, y.parameters[i].second))
        << b << ": " << x.parameters[i].first << " differs from the uninterrupted run's";
  }
  EXPECT_EQ(x.header.at("epoch"), y.header.at("epoch"));
}

// How a crashed run is continued: train resumes from last.pt when there is one; the others are
// simply run again.
int rerun(const std::string& what, const std::vector<std::string>& args, const std::vector<std::string>& resume_args,
          const fs::path& state, const fs::path& log) {
  CliProcess p(fs::exists(state) ? resume_args : args, log);
  const int rc = p.wait();
  EXPECT_EQ(rc, 0) << what << ": the re-run failed:\n" << p.output();
  return rc;
}

// ---------------------------------------------------------------------------------------------
// Kill, then resume

struct KillCase {
  std::string name;
  std::string kill_at;       ///< FVL_KILL_AT; empty: a SIGKILL at a random moment
  bool may_finish = false;   ///< the point may not come (a best.pt is written only when it improves)
};

std::string case_name(const testing::TestParamInfo<KillCase>& i) { return i.param.name; }

// Runs `args` once, killed at the case's point, or with SIGKILL once `moment` returns (a random
// moment); false (with the failure recorded) when it did not die so, or `moment` failed.
bool run_killed(const KillCase& k, const std::vector<std::string>& args, const fs::path& log,
                const std::function<bool(CliProcess&)>& moment) {
  CliProcess::Options o;
  if (!k.kill_at.empty()) o.env.push_back("FVL_KILL_AT=" + k.kill_at);
  CliProcess p(args, log, o);
  if (k.kill_at.empty()) {
    if (!moment(p)) {
      ADD_FAILURE() << "the moment to kill never came:\n" << p.output();
      return false;
    }
    p.signal(SIGKILL);
  }
  const int rc = p.wait();
  const bool ok = rc == 128 + SIGKILL || (k.may_finish && rc == 0);
  EXPECT_TRUE(ok) << rc << "\n" << p.output();
  return ok;
}

class KillSimulate : public testing::TestWithParam<KillCase> {};

TEST_P(KillSimulate, ResumedRunEqualsAnUninterruptedOne) {
  const fs::path& reference = reference_simulation();
  TempDir dir("fvl-kill-sim");
  const fs::path out = dir / "sim";
  const KillCase& k = GetParam();
  {
    ASSERT_TRUE(run_killed(k, simulate_args(out), dir / "first.log", [](CliProcess&) {
      std::this_thread::sleep_for(std::chrono::milliseconds(std::mt19937(42)() % 2500 + 200));
      return true;
    }));
  }
  // Which videos the killed run had finished (their track files must not be rewritten).
  const std::map<std::string, fs::file_time_type> finished = track_file_times(out / "store");
  std::this_thread::sleep_for(std::chrono::milliseconds(20));  // distinct mtimes for rewritten files
  ASSERT_EQ(rerun("simulate", simulate_args(out), simulate_args(out), out, dir / "second.log"), 0);
  expect_same_files(reference, out, {"simulation.json"});
  EXPECT_EQ(json_videos(reference / "simulation.json"), json_videos(out / "simulation.json"));
  EXPECT_TRUE(leftovers(out).empty()) << leftovers(out).front();
  for (const auto& [file, time] : finished)
    EXPECT_EQ(fs::last_write_time(out / "store" / file), time) << file << " of a finished video was redone";
  if (k.name == "MidSecondVideo") {
    EXPECT_EQ(finished.empty(), false) << "the first video should have been finished before the kill";
  }
}

INSTANTIATE_TEST_SUITE_P(Points, KillSimulate,
                         testing::Values(KillCase{"Early", "simulate frame:3"},
                                         KillCase{"MidSecondVideo", "simulate frame:60"},
                                         KillCase{"DuringStoreWrite", "commit store.json:2"},
                                         KillCase{"DuringMetadataWrite", "commit simulation.json:2"},
                                         KillCase{"RandomMoment", "", true}),
                         case_name);

class KillExtract : public testing::TestWithParam<KillCase> {};

TEST_P(KillExtract, ResumedRunEqualsAnUninterruptedOne) {
  const fs::path& reference = reference_extraction();
  const fs::path videos = reference_simulation() / "videos";
  TempDir dir("fvl-kill-extract");
  const fs::path out = dir / "store";
  const KillCase& k = GetParam();
  {
    ASSERT_TRUE(run_killed(k, extract_args(videos, out), dir / "first.log", [](CliProcess&) {
      std::this_thread::sleep_for(std::chrono::milliseconds(std::mt19937(7)() % 2000 + 300));
      return true;
    }));
  }
  const std::map<std::string, fs::file_time_type> finished = track_file_times(out);
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  CliProcess again(extract_args(videos, out), dir / "second.log");
  ASSERT_EQ(again.wait(), 0) << again.output();
  expect_same_files(reference, out);
  EXPECT_TRUE(leftovers(out).empty()) << leftovers(out).front();
  for (const auto& [file, time] : finished)
    EXPECT_EQ(fs::last_write_time(out / file), time) << file << " of a finished video was redone";
  if (!finished.empty()) {
    EXPECT_NE(again.output().find("already in"), std::string::npos) << again.output();
  }
  if (k.name == "MidSecondVideo") {
    EXPECT_FALSE(finished.empty());
  }
}

INSTANTIATE_TEST_SUITE_P(Points, KillExtract,
                         testing::Values(KillCase{"Early", "extract frame:5"},
                                         KillCase{"MidSecondVideo", "extract frame:60"},
                                         KillCase{"DuringStoreWrite", "commit store.json:1"},
                                         KillCase{"RandomMoment", "", true}),
                         case_name);

using TrainArgs = std::vector<std::string> (*)(const fs::path& out, int epochs, bool resume);

/// Kills a 4-epoch training run (`args`) at `k`'s point (with no point: at a moment after its first
/// epoch, up to `max_wait_ms` later), resumes it, and checks that it ends as the uninterrupted
/// `reference`: the same weights, the same loss curve, nothing left over.
void expect_resumed_run_as_reference(const KillCase& k, const fs::path& reference, TrainArgs args,
                                     unsigned wait_seed, unsigned max_wait_ms) {
  TempDir dir("fvl-kill-train");
  const fs::path run = dir / "run";
  ASSERT_TRUE(run_killed(k, args(run, 4, false), dir / "first.log", [&](CliProcess& p) {
    const bool started = test::wait_until(p, [&] { return fs::exists(run / "loss.csv"); });
    std::this_thread::sleep_for(std::chrono::milliseconds(std::mt19937(wait_seed)() % max_wait_ms));
    return started;
  }));
  ASSERT_EQ(rerun("train", args(run, 4, false), args(run, 4, true), run / "last.pt", dir / "second.log"), 0);
  expect_same_weights(reference / "last.pt", run / "last.pt");
  expect_same_weights(reference / "best.pt", run / "best.pt");
  EXPECT_EQ(loss_curve(reference), loss_curve(run));
  EXPECT_TRUE(leftovers(run).empty()) << leftovers(run).front();
}

class KillTrain : public testing::TestWithParam<KillCase> {};

TEST_P(KillTrain, ResumedRunEndsWithTheSameWeightsAndLossCurve) {
  expect_resumed_run_as_reference(GetParam(), reference_training(), train_args, 3, 300);
}

INSTANTIATE_TEST_SUITE_P(Points, KillTrain,
                         testing::Values(KillCase{"FirstEpoch", "train step:3"},
                                         KillCase{"MidEpoch", "train step:14"},
                                         KillCase{"DuringCheckpointWrite", "commit last.pt:2"},
                                         KillCase{"DuringBestWrite", "commit best.pt:2", true},
                                         // The final epoch's last.pt is whole, its loss curve not.
                                         KillCase{"BeforeTheFinalLossCurve", "commit loss.csv:4"},
                                         KillCase{"RandomMoment", "", true}),
                         case_name);

class KillEgoTrain : public testing::TestWithParam<KillCase> {};

TEST_P(KillEgoTrain, ResumedRunEndsWithTheSameWeightsAndLossCurve) {
  expect_resumed_run_as_reference(GetParam(), reference_ego_training(), ego_train_args, 5, 200);
}

INSTANTIATE_TEST_SUITE_P(Points, KillEgoTrain,
                         testing::Values(KillCase{"FirstEpoch", "train step:2"},
                                         KillCase{"MidEpoch", "train step:7"},
                                         KillCase{"DuringCheckpointWrite", "commit last.pt:2"},
                                         KillCase{"DuringBestWrite", "commit best.pt:2", true},
                                         KillCase{"BeforeTheFinalLossCurve", "commit loss.csv:4"},
                                         KillCase{"RandomMoment", "", true}),
                         case_name);

// ---------------------------------------------------------------------------------------------
// SIGINT and SIGTERM: a clean stop, said so, non-zero, resumable

TEST(Signals, EgoTrainStopsOnSigintAfterAWholeCheckpointAndResumes) {
  TempDir dir("fvl-sigint-ego");
  const fs::path run = dir / "run";
  CliProcess p(ego_train_args(run, 100000), dir / "train.log");
  ASSERT_TRUE(test::wait_until(p, [&] { return fs::exists(run / "loss.csv"); })) << p.output();
  p.signal(SIGINT);
  EXPECT_EQ(p.wait(), 128 + SIGINT) << p.output();
  const std::string log = p.output();
  EXPECT_NE(log.find("stopped by SIGINT"), std::string::npos) << log;
  EXPECT_NE(log.find("fvl train --resume --out " + run.string()), std::string::npos) << log;
  const int epoch = read_checkpoint(run / "last.pt").header.at("epoch");
  EXPECT_GE(epoch, 1);
  EXPECT_TRUE(leftovers(run).empty());
  CliProcess again(ego_train_args(run, epoch + 1, true), dir / "resume.log");
  EXPECT_EQ(again.wait(), 0) << again.output();
  EXPECT_EQ(read_checkpoint_header(run / "last.pt").at("epoch"), epoch + 1);
}

TEST(Signals, TrainStopsOnSigintAfterAWholeCheckpointAndResumes) {
  TempDir dir("fvl-sigint-train");
  const fs::path run = dir / "run";
  CliProcess p(train_args(run, 100000), dir / "train.log");
  ASSERT_TRUE(test::wait_until(p, [&] { return fs::exists(run / "loss.csv"); })) << p.output();
  p.signal(SIGINT);
  EXPECT_EQ(p.wait(), 128 + SIGINT) << p.output();
  const std::string log = p.output();
  EXPECT_NE(log.find("stopped by SIGINT"), std::string::npos) << log;
  EXPECT_NE(log.find("fvl train --resume --out " + run.string()), std::string::npos) << log;
  const int epoch = read_checkpoint(run / "last.pt").header.at("epoch");  // whole and verified
  EXPECT_GE(epoch, 1);
  EXPECT_TRUE(leftovers(run).empty());
  CliProcess again(train_args(run, epoch + 1, true), dir / "resume.log");
  EXPECT_EQ(again.wait(), 0) << again.output();
  EXPECT_EQ(read_checkpoint_header(run / "last.pt").at("epoch"), epoch + 1);
}

TEST(Signals, SimulateStopsOnSigtermKeepingFinishedVideos) {
  TempDir dir("fvl-sigterm-sim");
  const fs::path out = dir / "sim";
  CliProcess p(simulate_args(out, 40), dir / "sim.log");
  ASSERT_TRUE(test::wait_until(p, [&] { return fs::exists(out / "store" / "store.json"); })) << p.output();
  p.signal(SIGTERM);
  EXPECT_EQ(p.wait(), 128 + SIGTERM) << p.output();
  const std::string log = p.output();
  EXPECT_NE(log.find("stopped by SIGTERM"), std::string::npos) << log;
  EXPECT_NE(log.find("run the same command again"), std::string::npos) << log;
  const TrackSet kept = read_track_store(out / "store");
  EXPECT_GE(kept.videos.size(), 1u);
  EXPECT_LT(kept.videos.size(), 40u);
  EXPECT_TRUE(leftovers(out).empty()) << leftovers(out).front();
}

TEST(Signals, ExtractStopsOnSigint) {
  TempDir dir("fvl-sigint-extract");
  const fs::path out = dir / "store";
  CliProcess p(extract_args(reference_simulation() / "videos", out), dir / "extract.log");
  ASSERT_TRUE(test::wait_until(p, [&] { return fs::exists(out / "store.json"); })) << p.output();
  p.signal(SIGINT);
  const int rc = p.wait();
  if (rc == 0) GTEST_SKIP() << "the extraction ended before the signal arrived";
  EXPECT_EQ(rc, 128 + SIGINT) << p.output();
  EXPECT_NE(p.output().find("run the same command again to extract the rest"), std::string::npos) << p.output();
  EXPECT_GE(read_track_store(out).videos.size(), 1u);
  EXPECT_TRUE(leftovers(out).empty());
}

// ---------------------------------------------------------------------------------------------
// Writes that fail: a file-size limit stands in for a full disk

TEST(WriteFailure, TrainNamesTheFileAndKeepsTheLastCheckpoint) {
  TempDir dir("fvl-efbig-train");
  const fs::path run = dir / "run";
  ASSERT_EQ(run_to_end(train_args(run, 2), dir / "first.log"), 0) << log_of(dir / "first.log");
  const auto before = read_file(run / "last.pt");
  CliProcess::Options o;
  // Half of last.pt: room for config.json, loss.csv and best.pt (the model alone), not for last.pt
  // (model and training state). Not "a little less than last.pt": its size varies from run to
  // run by a few hundred bytes (torch's archive pads its records), so epoch 3's could come out
  // smaller than epoch 2's and fit.
  o.file_size_limit = static_cast<long>(before.size()) / 2;
  CliProcess p(train_args(run, 4, true), dir / "second.log", o);
  EXPECT_EQ(p.wait(), 2) << p.output();
  const std::string log = p.output();
  EXPECT_NE(log.find("File too large"), std::string::npos) << log;
  EXPECT_NE(log.find(run.string()), std::string::npos) << log;
  EXPECT_EQ(read_checkpoint(run / "last.pt").header.at("epoch"), 2) << "the previous checkpoint must stay whole";
  EXPECT_TRUE(leftovers(run).empty()) << leftovers(run).front();
}

TEST(WriteFailure, ExtractNamesTheFileAndKeepsTheStore) {
  TempDir dir("fvl-efbig-extract");
  const fs::path videos = dir / "videos", out = dir / "store";
  fs::create_directories(videos);
  const fs::path sim = reference_simulation() / "videos";
  fs::create_directory_symlink(sim / "sim0000", videos / "sim0000");
  ASSERT_EQ(run_to_end(extract_args(videos, out), dir / "first.log"), 0) << log_of(dir / "first.log");
  fs::create_directory_symlink(sim / "sim0001", videos / "sim0001");
  CliProcess::Options o;
  o.file_size_limit = 300;  // smaller than any track file
  CliProcess p(extract_args(videos, out), dir / "second.log", o);
  EXPECT_EQ(p.wait(), 2) << p.output();
  EXPECT_NE(p.output().find("File too large"), std::string::npos) << p.output();
  EXPECT_NE(p.output().find(out.string()), std::string::npos) << p.output();
  const TrackSet kept = read_track_store(out);
  ASSERT_EQ(kept.videos.size(), 1u);
  EXPECT_EQ(kept.videos[0].name, "sim0000");
  EXPECT_TRUE(leftovers(out).empty()) << leftovers(out).front();
}

TEST(WriteFailure, SimulateNamesTheFileAndKeepsTheStore) {
  TempDir dir("fvl-efbig-sim");
  const fs::path out = dir / "sim";
  {
    CliProcess::Options o;
    o.env.push_back("FVL_KILL_AT=simulate frame:60");  // in the second video
    CliProcess p(simulate_args(out), dir / "first.log", o);
    ASSERT_EQ(p.wait(), 128 + SIGKILL) << p.output();
  }
  const std::size_t videos = read_track_store(out / "store").videos.size();
  ASSERT_GE(videos, 1u);
  CliProcess::Options o;
  o.file_size_limit = 500;  // a frame does not fit
  CliProcess p(simulate_args(out), dir / "second.log", o);
  EXPECT_EQ(p.wait(), 2) << p.output();
  EXPECT_NE(p.output().find("File too large"), std::string::npos) << p.output();
  EXPECT_NE(p.output().find(out.string()), std::string::npos) << p.output();
  EXPECT_EQ(read_track_store(out / "store").videos.size(), videos);
}

// ---------------------------------------------------------------------------------------------
// One writer per output folder

TEST(OutputLock, SecondProcessOnTheSameOutIsRefusedNamingTheFirst) {
  TempDir dir("fvl-lock");
  const fs::path run = dir / "run";
  CliProcess first(train_args(run, 100000), dir / "first.log");
  ASSERT_TRUE(test::wait_until(first, [&] { return fs::exists(run / "loss.csv"); })) << first.output();
  CliProcess second(train_args(run, 100000, true), dir / "second.log");
  EXPECT_EQ(second.wait(), 2) << second.output();
  EXPECT_NE(second.output().find("is being written by another fvl process (pid " + std::to_string(first.pid())),
            std::string::npos)
      << second.output();
  // A killed holder blocks no one: the kernel drops its lock.
  first.signal(SIGKILL);
  EXPECT_EQ(first.wait(), 128 + SIGKILL);
  const int epoch = read_checkpoint_header(run / "last.pt").at("epoch");
  CliProcess third(train_args(run, epoch + 1, true), dir / "third.log");
  EXPECT_EQ(third.wait(), 0) << third.output();
}

TEST(OutputLock, ShardsShareAFolderButNotAShard) {
  TempDir dir("fvl-lock-shards");
  {
    const fvl::OutputLock a(dir.path(), "shard-0-of-2");
    const fvl::OutputLock b(dir.path(), "shard-1-of-2");  // side by side
    EXPECT_NE(test::input_error([&] { fvl::OutputLock c(dir.path(), "shard-0-of-2"); }).find("the same shard-0-of-2"),
              std::string::npos);
    EXPECT_NE(test::input_error([&] { fvl::OutputLock c(dir.path()); }).find("a shard"), std::string::npos);
  }
  // All released: the whole folder, then no shard beside it.
  const fvl::OutputLock whole(dir.path());
  EXPECT_NE(test::input_error([&] { fvl::OutputLock c(dir.path(), "shard-1-of-2"); }).find("whole folder"),
            std::string::npos);
  EXPECT_NE(test::input_error([&] { fvl::OutputLock c(dir.path()); }).find("pid "), std::string::npos);
}

TEST(OutputLock, ReleasedLockLeavesNoFile) {
  TempDir dir("fvl-lock-release");
  { const fvl::OutputLock a(dir.path()); }
  EXPECT_FALSE(fs::exists(dir / ".fvl-lock"));
}

TEST(StaleTemporaries, OnlyThoseOfDeadProcessesAreRemoved) {
  TempDir dir("fvl-stale");
  // A temporary of this (live) process, and one of a process that has ended.
  const fs::path mine = temp_path_beside(dir / "a.txt");
  write_file_atomic(dir / "keep.txt", "x");
  test::write_text(mine, "in progress");
  const pid_t child = ::fork();
  if (child == 0) ::_exit(0);
  int st = 0;
  ::waitpid(child, &st, 0);
  std::string dead = mine.filename().string();
  dead = std::regex_replace(dead, std::regex("-" + std::to_string(::getpid()) + "-"), "-" + std::to_string(child) + "-");
  test::write_text(dir / "sub" / dead, "left by a killed run");
  EXPECT_EQ(remove_stale_temp_files(dir.path()), 1u);
  EXPECT_TRUE(fs::exists(mine));
  EXPECT_FALSE(fs::exists(dir / "sub" / dead));
  EXPECT_TRUE(fs::exists(dir / "keep.txt"));
}

}  // namespace
}  // namespace fvl

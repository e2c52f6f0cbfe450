// The core helpers every layer shares: the number parser, lower-casing, the seeded draws, the job
// pool, the launchers' ranks, the version stamp and where fvl finds what it ships.

#include <algorithm>
#include <atomic>
#include <chrono>
#include <mutex>
#include <set>
#include <stdexcept>
#include <thread>
#include <cstdint>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "fvl/core/jobs.hpp"
#include "fvl/core/launcher.hpp"
#include "fvl/core/paths.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/core/random.hpp"
#include "fvl/core/text.hpp"
#include "fvl/core/version.hpp"
#include "support/progress_recorder.hpp"
#include "support/test_support.hpp"

namespace fvl {
namespace {

using test::input_error;

TEST(Progress, WithoutASinkNothingIsPrinted) {
  ASSERT_EQ(progress_sink(), nullptr) << "a library user has no sink until it installs one";
  testing::internal::CaptureStderr();
  testing::internal::CaptureStdout();
  {
    Progress p("work", 10, "items");
    for (int i = 0; i < 10; ++i) p.advance(1, "status");
    p.finish("done");
    EXPECT_EQ(p.done(), 10);
  }
  EXPECT_EQ(testing::internal::GetCapturedStdout(), "");
  EXPECT_EQ(testing::internal::GetCapturedStderr(), "");
}

TEST(Progress, TheInstalledSinkHearsEveryEventOnce) {
  const auto recorder = std::make_shared<test::ProgressRecorder>();
  {
    const ScopedProgressSink scope(recorder);
    Progress p("epoch 1/2", 0, "samples");
    p.set_total(7);
    p.advance(3, "loss 0.5");
    p.set_status("validating");  // heard with the next event
    p.advance(4);
    p.finish("val 0.25");
    p.finish("ignored");  // once only
    p.advance(1);         // after the end: counted, not reported
    Progress unfinished("destructor", 2, "frames");
    unfinished.advance();
  }
  EXPECT_EQ(progress_sink(), nullptr) << "the scope puts back the sink before it";
  const auto tasks = recorder->tasks();
  ASSERT_EQ(tasks.size(), 2u);
  EXPECT_EQ(tasks[0].label, "epoch 1/2");
  EXPECT_EQ(tasks[0].unit, "samples");
  EXPECT_EQ(tasks[0].begin_total, 0);
  EXPECT_EQ(tasks[0].updates, 2);
  EXPECT_EQ(tasks[0].finishes, 1);
  EXPECT_FALSE(tasks[0].updated_after_finish);
  EXPECT_EQ(tasks[0].done, 7);
  EXPECT_EQ(tasks[0].total, 7);
  EXPECT_EQ(tasks[0].status, "val 0.25");
  // A task left unfinished is finished by its destructor, with its figures.
  EXPECT_EQ(tasks[1].label, "destructor");
  EXPECT_EQ(tasks[1].finishes, 1);
  EXPECT_EQ(tasks[1].done, 1);
  EXPECT_EQ(tasks[1].total, 2);
}

TEST(Progress, ASinkInstalledLaterHearsOnlyTheTasksBegunAfter) {
  Progress before("before", 3);
  const auto recorder = std::make_shared<test::ProgressRecorder>();
  const ScopedProgressSink scope(recorder);
  before.advance();
  before.finish();
  Progress after("after", 3);
  after.finish();
  const auto tasks = recorder->tasks();
  ASSERT_EQ(tasks.size(), 1u);
  EXPECT_EQ(tasks[0].label, "after");
}

TEST(Progress, DurationsAsAPersonReadsThem) {
  EXPECT_EQ(format_duration(12.34), "12.3s");
  EXPECT_EQ(format_duration(185), "3m05s");
  EXPECT_EQ(format_duration(3720), "1h02m");
  EXPECT_EQ(format_duration(-1), "?");
}

TEST(Text, JoinOrListsInProse) {
  EXPECT_EQ(join_or({}), "");
  EXPECT_EQ(join_or({"x"}), "x");
  EXPECT_EQ(join_or({"x", "xe"}), "x or xe");
  EXPECT_EQ(join_or({"conv1d", "x", "xe", "xo", "xoe"}), "conv1d, x, xe, xo or xoe");
}

TEST(Text, Lowercase) {
  EXPECT_EQ(lowercase("Frame.PNG"), "frame.png");
  EXPECT_EQ(lowercase("RNN-ED-XOE"), "rnn-ed-xoe");
  EXPECT_EQ(lowercase(""), "");
  EXPECT_EQ(lowercase("\xc3\x89t\xc3\xa9"), "\xc3\x89t\xc3\xa9");  // bytes beyond ASCII unchanged
}

TEST(Text, NumbersAreTheWholeTokenAndFinite) {
  EXPECT_EQ(to_number("1.5"), 1.5);
  EXPECT_EQ(to_number("+2"), 2.0);
  EXPECT_EQ(to_number("-3e2"), -300.0);
  EXPECT_EQ(to_number("0.1"), 0.1);  // correctly rounded, as strtod
  EXPECT_EQ(to_number("1e-320"), 1e-320);  // subnormal: still a finite number
  for (const char* bad : {"", "+", "-", "1.5x", " 1", "1 ", "1,5", "0x10", "nan", "NaN", "inf", "-inf", "1e999", "++1"})
    EXPECT_FALSE(to_number(bad).has_value()) << '"' << bad << '"';
}

TEST(Text, Integers) {
  EXPECT_EQ(to_integer("3"), 3);
  EXPECT_EQ(to_integer("+3"), 3);
  EXPECT_EQ(to_integer("3.0"), 3);
  EXPECT_EQ(to_integer("3e0"), 3);
  EXPECT_EQ(to_integer("-2147483647"), -2147483647);
  EXPECT_EQ(to_integer("2147483647"), 2147483647);
  for (const char* bad : {"1.5", "2147483648", "1e300", "x", ""})
    EXPECT_FALSE(to_integer(bad).has_value()) << '"' << bad << '"';
}

TEST(Text, ParseErrorsNameThePlaceAndTheField) {
  EXPECT_EQ(parse_number("2.5", "f.txt:3", "field 2 (x)"), 2.5);
  EXPECT_EQ(input_error([] { parse_number("1O", "f.txt:3", "field 2 (x)"); }),
            "f.txt:3: field 2 (x): expected a number, got \"1O\"");
  EXPECT_EQ(input_error([] { parse_number("inf", "f.txt:3", "field 2 (x)"); }),
            "f.txt:3: field 2 (x) is not finite: \"inf\"");
  EXPECT_EQ(input_error([] { parse_number("nan", "f.txt:3", "field 2 (x)"); }), "f.txt:3: field 2 (x) is NaN: \"nan\"");
  EXPECT_EQ(input_error([] { parse_number("1e999", "f.txt:3"); }), "f.txt:3: is not finite: \"1e999\"");
  EXPECT_EQ(input_error([] { parse_number("x", "f.txt:3"); }), "f.txt:3: expected a number, got \"x\"");
  EXPECT_EQ(input_error([] { parse_integer("1.5", "f.txt:4", "frame"); }),
            "f.txt:4: frame: expected an integer, got \"1.5\"");
  EXPECT_EQ(parse_integer("-7", "f.txt:4", "frame"), -7);
  // A long token is cut, so a line of junk does not bury the place.
  const std::string junk(200, 'z');
  const std::string e = input_error([&] { parse_number(junk, "f.txt:5", "field 1"); });
  EXPECT_EQ(e, "f.txt:5: field 1: expected a number, got \"" + std::string(40, 'z') + "...\"");
}

// --- seeded draws ----------------------------------------------------------------------------

TEST(Random, UniformBelowIsInRangeAndUnbiased) {
  std::mt19937_64 rng(1);
  std::vector<int> count(3, 0);
  for (int i = 0; i < 30000; ++i) {
    const auto k = uniform_below(rng, 3);
    ASSERT_LT(k, 3u);
    ++count[k];
  }
  for (int c : count) EXPECT_NEAR(c, 10000, 400);  // > 6 sigma
  EXPECT_EQ(uniform_below(rng, 1), 0u);
  // n just above 2^63: half the draws are rejected, the rest are still in range.
  const std::uint64_t big = (std::uint64_t{1} << 63) + 1;
  for (int i = 0; i < 100; ++i) EXPECT_LT(uniform_below(rng, big), big);
}

TEST(Random, ShuffleIsAPermutationFixedByTheSeed) {
  std::vector<int> v(10);
  std::iota(v.begin(), v.end(), 0);
  std::mt19937_64 rng(42);
  portable_shuffle(v.begin(), v.end(), rng);
  std::vector<int> sorted = v;
  std::sort(sorted.begin(), sorted.end());
  for (int i = 0; i < 10; ++i) EXPECT_EQ(sorted[i], i);
  // mt19937_64's output is fixed by the standard, so is this order, with any standard library:
  // a training run's shuffle and validation split mean the same windows everywhere.
  std::vector<int> again(10);
  std::iota(again.begin(), again.end(), 0);
  std::mt19937_64 rng2(42);
  for (auto i = again.size(); i > 1; --i) {
    const std::uint64_t n = i, limit = UINT64_MAX - UINT64_MAX % n;
    std::uint64_t x;
    do x = rng2();
    while (x >= limit);
    std::swap(again[i - 1], again[x % n]);
  }
  EXPECT_EQ(v, again);
  EXPECT_EQ(v, (std::vector<int>{1, 7, 9, 0, 3, 8, 4, 2, 5, 6}));
  // Empty and one-element ranges draw nothing.
  std::vector<int> none, one{5};
  std::mt19937_64 a(3), b(3);
  portable_shuffle(none.begin(), none.end(), a);
  portable_shuffle(one.begin(), one.end(), a);
  EXPECT_EQ(a(), b());
  EXPECT_EQ(one, std::vector<int>{5});
}

// --- the job pool ----------------------------------------------------------------------------

TEST(Jobs, EveryIndexOnceOnAsManyThreadsAsAsked) {
  for (int jobs : {1, 3, 0, 50}) {
    std::mutex m;
    std::vector<int> runs(20, 0);
    std::set<std::thread::id> threads;
    run_jobs(20, jobs, [&](int i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(2));  // so every thread gets work
      std::lock_guard g(m);
      ++runs[static_cast<std::size_t>(i)];
      threads.insert(std::this_thread::get_id());
    });
    for (int r : runs) EXPECT_EQ(r, 1) << "jobs " << jobs;
    EXPECT_GE(threads.size(), 1u);
    if (jobs == 1) {
      EXPECT_EQ(threads.size(), 1u);
      EXPECT_EQ(*threads.begin(), std::this_thread::get_id());  // the caller's thread does the work
    }
    if (jobs == 3) {
      EXPECT_LE(threads.size(), 3u);
    }
    if (jobs == 50) {
      EXPECT_LE(threads.size(), 20u);
    }
  }
  run_jobs(0, 4, [](int) { FAIL() << "no task for count 0"; });
  EXPECT_EQ(job_threads(20, 3), 3);
  EXPECT_EQ(job_threads(2, 3), 2);
  EXPECT_EQ(job_threads(0, 3), 1);
  EXPECT_EQ(job_threads(1000, 0), static_cast<int>(std::max(1u, std::thread::hardware_concurrency())));
}

TEST(Jobs, TheFirstErrorStopsNewTasksAndIsRethrown) {
  std::atomic<int> started{0};
  try {
    run_jobs(1000, 2, [&](int i) {
      ++started;
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
      if (i == 3) throw std::runtime_error("video 3 failed");
    });
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_STREQ(e.what(), "video 3 failed");
  }
  // Indices 0-3, and the few the other thread began while index 3 failed.
  EXPECT_LT(started.load(), 100);
  EXPECT_GE(started.load(), 4);
  // Later errors of tasks already running are dropped, the first is kept.
  try {
    run_jobs(2, 2, [](int i) {
      if (i == 1) std::this_thread::sleep_for(std::chrono::milliseconds(200));
      throw std::runtime_error(i == 0 ? "first" : "second");
    });
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_STREQ(e.what(), "first");
  }
}

/// No launcher variables at all: what an interactive shell has.
test::ScopedEnv no_launcher() {
  return {{"RANK", nullptr},          {"WORLD_SIZE", nullptr},           {"LOCAL_RANK", nullptr},
          {"LOCAL_WORLD_SIZE", nullptr}, {"OMPI_COMM_WORLD_RANK", nullptr}, {"OMPI_COMM_WORLD_SIZE", nullptr},
          {"OMPI_COMM_WORLD_LOCAL_RANK", nullptr}, {"OMPI_COMM_WORLD_LOCAL_SIZE", nullptr}, {"PMI_RANK", nullptr},
          {"PMI_SIZE", nullptr},      {"MPI_LOCALRANKID", nullptr},      {"MPI_LOCALNRANKS", nullptr},
          {"SLURM_PROCID", nullptr},  {"SLURM_NTASKS", nullptr},         {"SLURM_STEP_NUM_TASKS", nullptr},
          {"SLURM_LOCALID", nullptr}, {"SLURM_STEP_NUM_NODES", nullptr}, {"SLURM_STEP_NODELIST", nullptr},
          {"SLURM_JOB_NODELIST", nullptr}, {"SLURM_NODELIST", nullptr}};
}

/// What the launcher variables set now must read as.
void expect_launch(const char* launcher, int rank, int world_size, int local_rank, bool single_machine,
                   const char* first_host = "") {
  const auto r = launch_rank_from_environment();
  ASSERT_TRUE(r) << launcher;
  EXPECT_EQ(r->launcher, launcher);
  EXPECT_EQ(r->rank, rank) << launcher;
  EXPECT_EQ(r->world_size, world_size) << launcher;
  EXPECT_EQ(r->local_rank, local_rank) << launcher;
  EXPECT_EQ(r->single_machine, single_machine) << launcher;
  EXPECT_EQ(r->first_host, first_host) << launcher;
}

TEST(Launcher, EachLaunchersVariables) {
  auto clean = no_launcher();
  EXPECT_FALSE(launch_rank_from_environment().has_value());
  {
    // 2 of the 4 ranks on this machine.
    test::ScopedEnv e{{"OMPI_COMM_WORLD_RANK", "1"}, {"OMPI_COMM_WORLD_SIZE", "4"}, {"OMPI_COMM_WORLD_LOCAL_RANK", "1"},
                      {"OMPI_COMM_WORLD_LOCAL_SIZE", "2"}};
    expect_launch("Open MPI", 1, 4, 1, false);
  }
  {
    test::ScopedEnv e{{"PMI_RANK", "0"}, {"PMI_SIZE", "2"}, {"MPI_LOCALNRANKS", "2"}};
    expect_launch("MPICH", 0, 2, 0, true);
  }
  {
    // srun: a job step of 8 tasks on 2 nodes; rank 0 runs on the step's first node.
    test::ScopedEnv e{{"SLURM_PROCID", "5"},  {"SLURM_NTASKS", "8"},         {"SLURM_STEP_NUM_TASKS", "8"},
                      {"SLURM_LOCALID", "1"}, {"SLURM_STEP_NUM_NODES", "2"}, {"SLURM_STEP_NODELIST", "gpu[007-008]"},
                      {"SLURM_JOB_NODELIST", "gpu[001-010]"}};
    expect_launch("srun", 5, 8, 1, false, "gpu007");
  }
  {
    // A batch script is not a step: its SLURM_PROCID 0 of SLURM_NTASKS is one process, not a launch.
    test::ScopedEnv e{{"SLURM_PROCID", "0"}, {"SLURM_NTASKS", "8"}};
    EXPECT_FALSE(launch_rank_from_environment().has_value());
  }
  {
    // mpirun inside a Slurm allocation: the MPI ranks, not the batch step's.
    test::ScopedEnv e{{"OMPI_COMM_WORLD_RANK", "3"}, {"OMPI_COMM_WORLD_SIZE", "4"}, {"SLURM_PROCID", "0"},
                      {"SLURM_NTASKS", "1"}};
    expect_launch("Open MPI", 3, 4, 0, false);
    // torchrun's variables, when exported, come first.
    test::ScopedEnv t{{"RANK", "2"}, {"WORLD_SIZE", "3"}, {"LOCAL_WORLD_SIZE", "3"}};
    expect_launch("torchrun", 2, 3, 0, true);
  }
}

TEST(Launcher, MalformedVariablesNameThemselves) {
  auto clean = no_launcher();
  {
    test::ScopedEnv e{{"OMPI_COMM_WORLD_RANK", "one"}, {"OMPI_COMM_WORLD_SIZE", "2"}};
    EXPECT_EQ(input_error([] { launch_rank_from_environment(); }),
              "OMPI_COMM_WORLD_RANK: expected an integer of at least 0, got 'one'");
  }
  {
    test::ScopedEnv e{{"PMI_RANK", "2"}, {"PMI_SIZE", "2"}};
    EXPECT_EQ(input_error([] { launch_rank_from_environment(); }), "PMI_RANK: is 2, outside 0..1 (PMI_SIZE is 2)");
  }
  {
    test::ScopedEnv e{{"WORLD_SIZE", "2"}};
    EXPECT_EQ(input_error([] { launch_rank_from_environment(); }), "RANK: is not set, but WORLD_SIZE is (torchrun)");
  }
  {
    test::ScopedEnv e{{"RANK", "1"}};  // a sharded job may give the count itself (--shard N)
    const auto r = launch_rank_from_environment();
    ASSERT_TRUE(r);
    EXPECT_EQ(r->world_size, 0);
    EXPECT_EQ(r->size_variable, "WORLD_SIZE");
  }
  {
    test::ScopedEnv e{{"SLURM_PROCID", "0"}, {"SLURM_STEP_NUM_TASKS", "0"}};
    EXPECT_NE(input_error([] { launch_rank_from_environment(); }).find("SLURM_STEP_NUM_TASKS"), std::string::npos);
  }
}

TEST(Launcher, TheFirstHostOfASlurmHostList) {
  EXPECT_EQ(first_slurm_host("node17", "L"), "node17");
  EXPECT_EQ(first_slurm_host("a,b,c", "L"), "a");
  EXPECT_EQ(first_slurm_host("node[01-04,07],gpu5", "L"), "node01");
  EXPECT_EQ(first_slurm_host("node[7,3-4]", "L"), "node7");
  EXPECT_EQ(first_slurm_host("rack[2-3]-ib", "L"), "rack2-ib");
  EXPECT_EQ(first_slurm_host("gpu5,node[01-04]", "L"), "gpu5");
  for (const char* bad : {"", ",a", "node[", "node]", "node[a-b]", "n[1-2]x[3]", "n[[1]]", "n[1;2]"})
    EXPECT_NE(input_error([&] { first_slurm_host(bad, "SLURM_STEP_NODELIST"); }).find("SLURM_STEP_NODELIST: not a Slurm host list"),
              std::string::npos)
        << '"' << bad << '"';
}

TEST(Version, EveryResultIsStampedWithTheVersionAndCommit) {
  const BuildInfo& b = build_info();
  EXPECT_FALSE(b.version.empty());
  EXPECT_EQ(std::count(b.version.begin(), b.version.end(), '.'), 2) << b.version;  // CMakeLists.txt's x.y.z
  // A git checkout gives the full hash, "-dirty" after it when edited; a tree outside git "unknown".
  if (b.commit != "unknown") {
    ASSERT_GE(b.commit.size(), 40u) << b.commit;
    EXPECT_TRUE(std::all_of(b.commit.begin(), b.commit.begin() + 40, [](char c) { return std::isxdigit(c); }));
    EXPECT_TRUE(b.commit.size() == 40 || b.commit.substr(40) == "-dirty") << b.commit;
  }
  EXPECT_EQ(version_line().rfind("fvl " + b.version + " (commit " + b.commit.substr(0, 12), 0), 0u) << version_line();
  nlohmann::json j = {{"table", 1}};
  stamp_build(j);
  EXPECT_EQ(j.at("fvl_version"), b.version);
  EXPECT_EQ(j.at("fvl_commit"), b.commit);
  EXPECT_EQ(j.at("table"), 1);
}

TEST(Paths, WhatFvlShipsIsFoundBesideTheProgramAndTheDataFolderIsAsked) {
  // The build folder mirrors the install's share/fvl (tests run from build/tests).
  EXPECT_TRUE(std::filesystem::equivalent(models_dir(), test::source_dir() / "models"));
  EXPECT_TRUE(std::filesystem::exists(share_dir() / "bench" / "reference_rnn_ed.py"));
  EXPECT_TRUE(std::filesystem::exists(share_dir() / "python" / "fvl_torch.py"));
  {
    test::ScopedEnv e{{"FVL_MODELS_DIR", "/somewhere/models"}};
    EXPECT_EQ(models_dir(), std::filesystem::path("/somewhere/models"));
    EXPECT_EQ(default_detector_model(), std::filesystem::path("/somewhere/models/yolox-nano/yolox_nano.onnx"));
  }
  {
    test::ScopedEnv e{{"FVL_DATA_DIR", nullptr}};
    EXPECT_TRUE(data_dir().empty());
    EXPECT_NE(missing_data_hint("kitti-raw").find("`data_dir=DIR` or FVL_DATA_DIR=DIR"), std::string::npos);
    test::ScopedEnv d{{"FVL_DATA_DIR", "/data/kitti"}};
    EXPECT_EQ(data_dir(), std::filesystem::path("/data/kitti"));
    EXPECT_NE(missing_data_hint("kitti-raw").find("kitti-raw is not in the data folder /data/kitti"), std::string::npos);
  }
}

}  // namespace
}  // namespace fvl

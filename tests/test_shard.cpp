// Sharding by video (core/shard.hpp): the shard a process takes from --shard and the environment;
// .npz archives with equal arrays have equal bytes; `fvl simulate` and `fvl extract --videos` in
// N shards writing one store give the same track files, byte for byte, as one unsharded run, and
// the store reads as that run's (before and after `fvl store merge`).
#include <gtest/gtest.h>

#include <chrono>
#include <cstdlib>
#include <map>
#include <optional>
#include <thread>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "fvl/core/io.hpp"
#include "fvl/core/shard.hpp"
#include "fvl/data/npz.hpp"
#include "fvl/data/store.hpp"
#include "support/test_support.hpp"

namespace fs = std::filesystem;
using namespace fvl;

namespace {

/// No launcher variables: what an interactive shell has.
test::ScopedEnv clean_env() {
  return {{"SLURM_ARRAY_TASK_ID", nullptr}, {"SLURM_ARRAY_TASK_MIN", nullptr}, {"SLURM_ARRAY_TASK_COUNT", nullptr},
          {"RANK", nullptr},                {"WORLD_SIZE", nullptr},           {"SLURM_PROCID", nullptr},
          {"SLURM_NTASKS", nullptr},        {"SLURM_STEP_NUM_TASKS", nullptr}, {"OMPI_COMM_WORLD_RANK", nullptr},
          {"OMPI_COMM_WORLD_SIZE", nullptr}, {"PMI_RANK", nullptr},            {"PMI_SIZE", nullptr},
          {"JOB_COMPLETION_INDEX", nullptr}};
}

/// Every file under `dir`/tracks: name -> bytes.
std::map<std::string, std::string> track_files(const fs::path& dir) {
  std::map<std::string, std::string> out;
  for (const auto& e : fs::directory_iterator(dir / "tracks")) out[e.path().filename().string()] = read_file(e.path());
  return out;
}

/// A store's contents as read: videos in order with their metadata, tracks with their arrays.
std::string read_back(const fs::path& dir) {
  const TrackSet s = read_track_store(dir);
  std::string all;
  for (const VideoInfo& v : s.videos)
    all += fmt::format("{} {}x{} {} {} {} {}\n", v.name, v.width, v.height, v.fps, v.source, to_string(v.split),
                       v.flow_convention);
  for (const Track& t : s.tracks) all += t.video + "/" + std::to_string(t.id) + "\n" + encode_npy(track_to_npz(t)["bbox"]);
  return all;
}

}  // namespace

TEST(Shard, FromTheOptionAndTheEnvironment) {
  auto env = clean_env();
  Shard s = resolve_shard("");
  EXPECT_FALSE(s.sharded());
  EXPECT_TRUE(s.takes(5));
  s = resolve_shard("1/3");
  EXPECT_EQ(s.index, 1);
  EXPECT_EQ(s.count, 3);
  EXPECT_EQ(s.tag(), "shard-1-of-3");
  EXPECT_TRUE(s.takes(4));
  EXPECT_FALSE(s.takes(3));
  EXPECT_NE(test::input_error([] { resolve_shard("3/3"); }).find("outside 0..2"), std::string::npos);
  EXPECT_NE(test::input_error([] { resolve_shard("a/3"); }).find("`shard`"), std::string::npos);
  EXPECT_NE(test::input_error([] { resolve_shard("4"); }).find("give I/4"), std::string::npos);
  {
    // A Slurm job array (--array=5-8): SLURM_PROCID is 0 of 1 in every task, the array numbers count.
    test::ScopedEnv slurm{{"SLURM_ARRAY_TASK_ID", "7"}, {"SLURM_ARRAY_TASK_MIN", "5"}, {"SLURM_ARRAY_TASK_COUNT", "4"},
                    {"SLURM_PROCID", "0"}, {"SLURM_NTASKS", "1"}};
    s = resolve_shard("");
    EXPECT_EQ(s.index, 2);
    EXPECT_EQ(s.count, 4);
    EXPECT_EQ(s.source, "SLURM_ARRAY_TASK_ID");
    EXPECT_EQ(resolve_shard("1/2").index, 1);  // the option wins
  }
  {
    test::ScopedEnv torchrun{{"RANK", "1"}, {"WORLD_SIZE", "2"}};
    EXPECT_EQ(resolve_shard("").tag(), "shard-1-of-2");
  }
  {
    test::ScopedEnv k8s{{"JOB_COMPLETION_INDEX", "3"}};
    EXPECT_EQ(resolve_shard("5").tag(), "shard-3-of-5");
    EXPECT_NE(test::input_error([] { resolve_shard(""); }).find("JOB_COMPLETION_INDEX"), std::string::npos);
  }
  {
    test::ScopedEnv bad{{"RANK", "x"}, {"WORLD_SIZE", "2"}};
    EXPECT_NE(test::input_error([] { resolve_shard(""); }).find("RANK"), std::string::npos);
  }
}

TEST(Shard, EqualArraysGiveEqualNpzBytes) {
  test::TempDir dir;
  NpzArchive a;
  a["x"] = NpyArray::from_floats({1, 2, 3}, {3});
  a["y"] = NpyArray::from_int64({4, 5}, {2});
  write_npz(dir / "a.npz", a);
  // DOS times have a 2 s resolution: a write time in the entries would now differ.
  std::this_thread::sleep_for(std::chrono::milliseconds(2100));
  write_npz(dir / "b.npz", a);
  const std::string bytes = read_file(dir / "a.npz");
  EXPECT_EQ(bytes, read_file(dir / "b.npz"));
  // The first local header's time and date: 00:00:00, 1980-01-01.
  ASSERT_GT(bytes.size(), 14u);
  ASSERT_EQ(bytes.substr(0, 4), std::string("PK\x03\x04", 4));
  EXPECT_EQ(bytes.substr(10, 4), std::string("\x00\x00\x21\x00", 4));
  EXPECT_EQ(read_npz(dir / "b.npz").at("y").to_doubles("y"), (std::vector<double>{4, 5}));
}

TEST(Shard, SimulateShardsUniteToTheUnshardedRun) {
  auto env = clean_env();
  test::TempDir one("shard-one"), many("shard-many");
  const std::string args = " --videos 5 --min-seconds 3 --max-seconds 4 --seed 7 --no-render --no-stats --jobs 1";
  auto r = test::run_cli("simulate --out '" + one.path().string() + "'" + args);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = test::run_cli("simulate --out '" + many.path().string() + "'" + args + " --shard 0/2");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("simulated 3 videos"), std::string::npos) << r.output;
  {
    // The other shard as a Slurm array task would run it.
    test::ScopedEnv slurm{{"SLURM_ARRAY_TASK_ID", "1"}, {"SLURM_ARRAY_TASK_COUNT", "2"}};
    r = test::run_cli("simulate --out '" + many.path().string() + "'" + args);
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_NE(r.output.find("simulated 2 videos"), std::string::npos) << r.output;
  }
  EXPECT_TRUE(fs::exists(many / "store/store.shard-0-of-2.json"));
  EXPECT_TRUE(fs::exists(many / "simulation.shard-1-of-2.json"));
  const auto files = track_files(one / "store");
  EXPECT_GT(files.size(), 5u);
  EXPECT_EQ(files, track_files(many / "store"));  // byte for byte
  EXPECT_EQ(read_back(one / "store"), read_back(many / "store"));

  // A re-run of a shard finds its videos in the store.
  r = test::run_cli("simulate --out '" + many.path().string() + "'" + args + " --shard 0/2");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("simulated 0 videos"), std::string::npos) << r.output;
  nlohmann::json meta = nlohmann::json::parse(read_file(many / "simulation.shard-0-of-2.json"));
  EXPECT_EQ(meta["videos"].size(), 3u);  // the earlier run's summaries kept

  r = test::run_cli("store merge '" + (many / "store").string() + "'");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("merged 2 shard files"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(many / "store/store.shard-0-of-2.json"));
  EXPECT_EQ(read_file(one / "store/store.json"), read_file(many / "store/store.json"));
}

namespace {
// A small video: a textured car crossing a textured background, `speed` px per frame.
void write_video(const fs::path& dir, unsigned seed, double speed) {
  constexpr int kW = 160, kH = 96, kFrames = 8;
  cv::Mat bg(kH, kW, CV_8U), car(20, 32, CV_8U);
  cv::RNG rng(seed);
  rng.fill(bg, cv::RNG::UNIFORM, 0, 256);
  rng.fill(car, cv::RNG::UNIFORM, 0, 256);
  cv::GaussianBlur(bg, bg, {0, 0}, 1.5);
  cv::GaussianBlur(car, car, {0, 0}, 1.0);
  std::string mot;
  fs::create_directories(dir / "frames");
  for (int i = 0; i < kFrames; ++i) {
    cv::Mat img = bg.clone();
    const int x = 24 + static_cast<int>(speed * i);
    car.copyTo(img(cv::Rect(x, 40, 32, 20)));
    cv::imwrite((dir / "frames" / fmt::format("{:06d}.png", i + 1)).string(), img);
    mot += fmt::format("{},-1,{},40,32,20,0.9,-1,-1\n", i + 1, x);
  }
  test::write_text(dir / "detections.txt", mot);
  test::write_text(dir / "camera.json", R"({"fx": 100, "fy": 100, "cx": 80, "cy": 48, "fps": 10,
                                            "camera_height_m": 1.5, "pitch_deg": 0})");
}
}  // namespace

TEST(Shard, ExtractShardsUniteToTheUnshardedRun) {
  auto env = clean_env();
  test::TempDir dir("shard-extract");
  for (int v = 0; v < 5; ++v) write_video(dir / "videos" / fmt::format("v{}", v), 10 + v, 2.0 + v);
  const std::string args = fmt::format(" --videos '{}' --min-hits 1 --dis-preset medium --jobs 1", (dir / "videos").string());
  auto r = test::run_cli("--threads 1 extract --out '" + (dir / "one").string() + "'" + args);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (int i = 0; i < 3; ++i) {
    r = test::run_cli(fmt::format("--threads 1 extract --out '{}'{} --shard {}/3", (dir / "many").string(), args, i));
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_NE(r.output.find(fmt::format("{} extracted", i < 2 ? 2 : 1)), std::string::npos) << r.output;
  }
  const auto files = track_files(dir / "one");
  EXPECT_EQ(files.size(), 5u);
  EXPECT_EQ(files, track_files(dir / "many"));  // byte for byte
  EXPECT_EQ(read_back(dir / "one"), read_back(dir / "many"));  // same splits too: drawn over all videos

  // A re-run skips what its shard did; --replace of another shard's video is refused.
  r = test::run_cli(fmt::format("--threads 1 extract --out '{}'{} --shard 1/3", (dir / "many").string(), args));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("0 extracted, 2 already in"), std::string::npos) << r.output;
  r = test::run_cli(fmt::format("--threads 1 extract --out '{}'{} --shard 0/1 --replace", (dir / "many").string(), args));
  EXPECT_NE(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("store.shard-"), std::string::npos) << r.output;
  r = test::run_cli("store merge '" + (dir / "many").string() + "'");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(read_back(dir / "one"), read_back(dir / "many"));
}

TEST(Shard, AVideoInTwoShardFilesIsAnError) {
  test::TempDir dir;
  Track t;
  t.video = "v";
  t.id = 1;
  t.frames = {1, 2};
  t.boxes = {{10, 10, 4, 4}, {11, 10, 4, 4}};
  const VideoInfo v{"v", 100, 50, 10, "test", Split::Train};
  TrackStoreWriter(dir.path(), "shard-0-of-2").add_video(v, {t});
  fs::copy_file(dir / "store.shard-0-of-2.json", dir / "store.shard-1-of-2.json");
  const std::string m = test::input_error([&] { read_track_store(dir.path()); });
  EXPECT_NE(m.find("store.shard-1-of-2.json"), std::string::npos) << m;
  EXPECT_NE(m.find("also listed in"), std::string::npos) << m;
}

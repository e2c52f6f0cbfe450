// The whole chain on real video, as a dashcam user runs it (README, "Your own dashcam video"):
// 60 real KITTI frames (kitti-raw/residential-268 of the data folder, docs/DATA.md) -> YOLOX-Nano
// -> SORT -> DIS flow -> O_t -> visual odometry with the camera of calib.txt -> track store -> fvl
// predict with the shipped models (no --model) -> drawn frames, and fvl eval on the store; fvl
// predict on the frames alone, live, against the replay of the store it wrote. Skips when the
// data folder lacks the frames.
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include <fmt/format.h>

#include "fvl/core/io.hpp"
#include "fvl/core/paths.hpp"
#include "fvl/data/store.hpp"
#include "support/test_support.hpp"

using namespace fvl;
namespace fs = std::filesystem;

namespace {

fs::path sequence() { return test::data_dir() / "kitti-raw" / "residential-268"; }

// A frames folder `dir` of the sequence's frames first..last - 1, as links (nothing copied).
void link_frames(const fs::path& dir, int first, int last) {
  fs::create_directories(dir);
  for (int f = first; f < last; ++f) {
    const std::string name = fmt::format("{:06d}.jpg", f);
    fs::create_symlink(sequence() / "image_02" / name, dir / name);
  }
}

TEST(RealVideo, DetectorToDrawnPredictions) {
  if (!fs::exists(sequence() / "image_02" / "000199.jpg"))
    GTEST_SKIP() << test::missing_data("kitti-raw/residential-268");
  test::TempDir dir("fvl-real");
  // Frames 140..199: parked cars passing on both sides, an oncoming car.
  const fs::path frames = dir / "residential" / "image_02";
  link_frames(frames, 140, 200);
  auto r = test::run_cli(fmt::format("extract --frames {} --camera {} --train-fraction 0 --out {}", frames.string(),
                                     (sequence() / "calib.txt").string(), (dir / "store").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("speed per stage: detect "), std::string::npos) << r.output;
  const TrackSet store = read_track_store(dir / "store");
  ASSERT_EQ(store.videos.size(), 1u);
  EXPECT_EQ(store.videos[0].name, "residential");
  int windows_tracks = 0;
  for (const Track& t : store.tracks) {
    EXPECT_TRUE(t.has_flow() && t.has_ego()) << t.id;
    windows_tracks += t.size() >= 20;
  }
  EXPECT_GE(windows_tracks, 3) << "tracks long enough for a window of 10 + 10 frames";

  // No --model: the pretrained KITTI-camera models; the store has ego poses, so XOE and Conv1D.
  r = test::run_cli(fmt::format("predict --frames {} --store {} --best-frames 2 --no-video --png-every 30 --out {}",
                                frames.string(), (dir / "store").string(), (dir / "pred").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("no --model: the pretrained models"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("best frame "), std::string::npos) << r.output;
  EXPECT_TRUE(fs::exists(dir / "pred" / "best")) << r.output;
  // One step ahead (0.1 s), each model's box is close to the tracker's next box: on the car.
  std::istringstream csv(read_file(dir / "pred" / "predictions.csv"));
  std::string line;
  std::getline(csv, line);
  std::map<std::string, std::vector<double>> offsets;  // model -> |centre error| / true width at step 1
  while (std::getline(csv, line)) {
    std::vector<std::string> f;
    std::stringstream ss(line);
    for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
    if (f.size() < 14 || f[5] != "1" || f[10].empty() || f[4] != "0") continue;
    const double dx = std::stod(f[6]) - std::stod(f[10]), dy = std::stod(f[7]) - std::stod(f[11]);
    offsets[f[1]].push_back(std::hypot(dx, dy) / std::stod(f[12]));
  }
  for (const char* model : {"RNN-ED-XOE", "Conv1D"}) {
    ASSERT_GE(offsets[model].size(), 20u) << model;
    auto v = offsets[model];
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    EXPECT_LT(v[v.size() / 2], 0.15) << model << ": median centre error at 0.1 s, in box widths";
  }

  // Table II on the store's windows, the baselines beside a shipped model.
  r = test::run_cli(fmt::format("eval --data {} --split all --models linear,constaccel,xo --checkpoint xo={} --json {}",
                                (dir / "store").string(), (models_dir() / "kitti" / "rnn-ed-xo.pt").string(),
                                (dir / "eval.json").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("RNN-ED-XO"), std::string::npos) << r.output;
}

TEST(RealVideo, PredictWithNothingButFramesRunsTheExtractionFirst) {
  if (!fs::exists(sequence() / "image_02" / "000029.jpg"))
    GTEST_SKIP() << test::missing_data("kitti-raw/residential-268");
  test::TempDir dir("fvl-real-predict");
  const fs::path frames = dir / "drive" / "frames";
  link_frames(frames, 0, 30);
  const std::string args = fmt::format("predict --frames {} --camera {} --no-video --out {}", frames.string(),
                                       (sequence() / "calib.txt").string(), (dir / "pred").string());
  auto r = test::run_cli(args);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("no --detections or --store: detecting and tracking with yolox_nano.onnx"), std::string::npos)
      << r.output;
  // The store is kept, with the ego poses of the visual odometry, so the -E model ran with E
  // predicted from them.
  const TrackSet store = read_track_store(dir / "pred" / "store");
  ASSERT_EQ(store.videos.size(), 1u);
  EXPECT_EQ(store.videos[0].name, "drive");
  ASSERT_FALSE(store.tracks.empty());
  for (const Track& t : store.tracks) EXPECT_TRUE(t.has_flow() && t.has_ego()) << t.id;
  EXPECT_NE(r.output.find("future ego-motion E: predicted from the past poses by ConstVel"), std::string::npos)
      << r.output;
  const std::string live = read_file(dir / "pred" / "predictions.csv");
  EXPECT_NE(live.find(",RNN-ED-XOE,"), std::string::npos);
  // The predictions made frame by frame as the frames came are those of the store the run wrote,
  // replayed: the live path saw nothing the store does not hold, and nothing from a later frame.
  r = test::run_cli(fmt::format("predict --frames {} --store {} --no-video --no-png --out {}", frames.string(),
                                (dir / "pred" / "store").string(), (dir / "replay").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(live, read_file(dir / "replay" / "predictions.csv"));
  // Run again: the store is redone, not added to.
  r = test::run_cli(args);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(read_track_store(dir / "pred" / "store").tracks.size(), store.tracks.size());
  // --poses belongs to --detections or --store.
  r = test::run_cli(args + " --poses " + (dir / "nope.txt").string());
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--poses: needs --detections"), std::string::npos) << r.output;
}

}  // namespace

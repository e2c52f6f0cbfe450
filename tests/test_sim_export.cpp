// `fvl simulate` end to end: the output contract, determinism per seed and across --jobs, the
// track store loads, bad settings name the file and key.
#include <filesystem>
#include <fstream>
#include <map>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "fvl/core/io.hpp"
#include "fvl/data/detections.hpp"
#include "fvl/data/flo.hpp"
#include "fvl/data/store.hpp"
#include "fvl/sim/motion_field.hpp"
#include "fvl/sim/simulator.hpp"
#include "support/progress_recorder.hpp"
#include "support/test_support.hpp"

namespace fs = std::filesystem;
using namespace fvl;

namespace {
template <class T>
void append_bytes(std::string& s, const std::vector<T>& v) {
  s.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
}

std::string slurp_store(const fs::path& dir) {
  // store.json's bytes and every track's arrays, bit for bit (the .npz members carry the zip
  // entries' write times, so the archives' own bytes differ from run to run).
  std::string all = read_file(dir / "store.json");
  for (const Track& t : read_track_store(dir).tracks) {
    all += t.video + "/" + std::to_string(t.id) + "/" + t.label + "\n";
    append_bytes(all, t.frames);
    append_bytes(all, t.boxes);
    append_bytes(all, t.flow);
    append_bytes(all, t.ego);
  }
  return all;
}
}  // namespace

TEST(SimExport, StoreOnlySetIsDeterministicAndLoads) {
  test::TempDir a("sim-a"), b("sim-b"), c("sim-c");
  const std::string args = " --videos 3 --min-seconds 4 --max-seconds 6 --seed 11 --no-render --no-stats";
  auto r = test::run_cli("simulate --out '" + a.path().string() + "'" + args + " --jobs 1");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = test::run_cli("simulate --out '" + b.path().string() + "'" + args + " --jobs 2");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(slurp_store(a / "store"), slurp_store(b / "store"));  // any --jobs, same bytes
  r = test::run_cli("simulate --out '" + c.path().string() + "' --videos 3 --min-seconds 4 --max-seconds 6 --seed 12 --no-render --no-stats");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(slurp_store(a / "store"), slurp_store(c / "store"));

  const TrackSet set = read_track_store(a / "store");
  ASSERT_EQ(set.videos.size(), 3u);
  EXPECT_EQ(set.videos[0].name, "sim0000");
  std::size_t train = 0;
  for (const VideoInfo& v : set.videos) {
    EXPECT_EQ(v.source, "simulator");
    EXPECT_EQ(v.width, 1280);
    EXPECT_EQ(v.height, 640);
    EXPECT_DOUBLE_EQ(v.fps, 10);
    train += v.split == Split::Train;
  }
  EXPECT_EQ(train, 2u);  // 70% of 3, rounded
  ASSERT_FALSE(set.tracks.empty());
  for (const Track& t : set.tracks) {
    EXPECT_TRUE(t.has_flow());
    EXPECT_TRUE(t.has_ego());
    EXPECT_GE(t.frames.front(), 1);
    EXPECT_TRUE(t.label == "Car" || t.label == "Van" || t.label == "Truck");
    for (const Box& box : t.boxes) {
      EXPECT_GE(box.x1(), -1e-3);  // clipped to the image (cx +- w/2 rounds)
      EXPECT_LE(box.x2(), 1280 + 1e-3);
      EXPECT_GE(box.h, 16);
    }
  }
  const auto meta = nlohmann::json::parse(read_file(a / "simulation.json"));
  EXPECT_EQ(meta["seed"], 11);
  EXPECT_EQ(meta["videos"].size(), 3u);
  EXPECT_TRUE(meta["videos"][0].contains("ego_plan"));
}

TEST(SimExport, RenderedVideoFiles) {
  test::TempDir out("sim-render");
  const auto r = test::run_cli("simulate --out '" + out.path().string() +
                               "' --videos 2 --render-videos 1 --min-seconds 2 --max-seconds 2 --width 320 --height 160 --write-motion");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const fs::path v = out / "videos" / "sim0000";
  EXPECT_TRUE(fs::exists(v / "frames" / "000001.png"));
  EXPECT_TRUE(fs::exists(v / "frames" / "000020.png"));
  EXPECT_FALSE(fs::exists(v / "frames" / "000021.png"));
  EXPECT_TRUE(fs::exists(v / "motion" / "000020.flo"));
  EXPECT_FALSE(fs::exists(v / "motion" / "000001.flo"));  // the first frame has no predecessor to move from
  const cv::Mat flo = read_flo(v / "motion" / "000002.flo");
  EXPECT_EQ(flo.cols, 320);
  const auto cam = nlohmann::json::parse(read_file(v / "camera.json"));
  EXPECT_EQ(cam["width"], 320);
  EXPECT_DOUBLE_EQ(cam["camera_height_m"].get<double>(), 1.4);
  // ego_poses: a header, then one line per frame; odometry: 12 numbers per frame, identity first.
  std::ifstream poses(v / "ego_poses.txt");
  std::string line;
  std::getline(poses, line);
  EXPECT_EQ(line[0], '#');
  int n = 0;
  while (std::getline(poses, line)) ++n;
  EXPECT_EQ(n, 20);
  std::ifstream odo(v / "odometry.txt");
  double m[12];
  for (double& x : m) odo >> x;
  EXPECT_NEAR(m[0], 1, 1e-9);
  EXPECT_NEAR(m[3], 0, 1e-9);
  // gt.txt and detections.txt are MOT files the detection reader takes.
  const auto gt = read_detections(v / "gt.txt");
  const auto det = read_detections(v / "detections.txt");
  for (const Detection& d : det) EXPECT_EQ(d.id, -1);
  // gt.txt's class is the kind the store labels the track with: 1 Car, 2 Van, 3 Truck.
  const TrackSet set = read_track_store(out / "store");
  ASSERT_EQ(set.videos.size(), 2u);  // the store has every video, rendered or not
  std::map<int, std::string> label;
  for (const Track& t : set.tracks)
    if (t.video == "sim0000") label[t.id] = t.label;
  ASSERT_FALSE(gt.empty());
  for (const Detection& g : gt) {
    EXPECT_GE(g.id, 1);
    EXPECT_GE(g.visibility, 0.3);
    ASSERT_TRUE(label.count(g.id)) << g.id;
    const std::string& l = label[g.id];
    EXPECT_EQ(g.class_id, l == "Car" ? 1 : l == "Van" ? 2 : 3) << l;
  }
  EXPECT_FALSE(fs::exists(out / "videos" / ".staging-sim0000"));
  EXPECT_FALSE(fs::exists(out / "videos" / "sim0001"));  // --render-videos 1
  const auto meta = nlohmann::json::parse(read_file(out / "simulation.json"));
  EXPECT_TRUE(meta["videos"][0]["rendered"].get<bool>());
  EXPECT_FALSE(meta["videos"][1]["rendered"].get<bool>());
}

TEST(SimExport, ReportsProgressToTheInstalledSinkOnly) {
  sim::SimSettings s;
  s.videos = 2;
  s.seed = 3;
  s.scenario.min_seconds = s.scenario.max_seconds = 2;
  s.render = false;
  s.stats = false;
  s.jobs = 1;
  test::TempDir quiet("fvl-sim-quiet"), heard("fvl-sim-heard");
  // A program that installs no sink gets no output from the library.
  testing::internal::CaptureStderr();
  testing::internal::CaptureStdout();
  const sim::SimulationReport a = sim::simulate_set(s, quiet.path());
  EXPECT_EQ(testing::internal::GetCapturedStdout(), "");
  EXPECT_EQ(testing::internal::GetCapturedStderr(), "");
  const auto recorder = std::make_shared<test::ProgressRecorder>();
  const ScopedProgressSink scope(recorder);
  const sim::SimulationReport b = sim::simulate_set(s, heard.path());
  EXPECT_EQ(a.frames, b.frames);
  const auto tasks = recorder->tasks();
  ASSERT_EQ(tasks.size(), 1u);
  EXPECT_EQ(tasks[0].label, "simulate");
  EXPECT_EQ(tasks[0].unit, "frames");
  EXPECT_EQ(tasks[0].begin_total, b.frames);
  EXPECT_EQ(tasks[0].done, b.frames);
  EXPECT_EQ(tasks[0].updates, 2) << "one advance per video";
  EXPECT_EQ(tasks[0].finishes, 1);
  EXPECT_FALSE(tasks[0].updated_after_finish);
}

TEST(SimExport, BadSettingsNameTheirPlace) {
  test::TempDir out("sim-bad");
  test::write_text(out / "config.json", R"({"det_miss": 0.1, "no_such_key": 3})");
  auto r = test::run_cli("simulate --out '" + (out / "o").string() + "' --config '" + (out / "config.json").string() + "'");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.output.find("config.json:no_such_key"), std::string::npos) << r.output;
  r = test::run_cli("simulate --out '" + (out / "o").string() + "' --det-miss 1.5 --no-render");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.output.find("det-miss"), std::string::npos) << r.output;
  r = test::run_cli("simulate --out '" + (out / "o").string() + "' --min-seconds 20 --max-seconds 10 --no-render");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.output.find("max_seconds"), std::string::npos) << r.output;
}

TEST(SimExport, RendersForAGivenCamera) {
  // A KITTI calib (P2 of the tracking benchmark): no image size in the file, so KITTI's 1242 x 375.
  test::TempDir out("sim-camera");
  test::write_text(out / "calib.txt",
                   "P0: 721.5377 0 609.5593 0 0 721.5377 172.854 0 0 0 1 0\n"
                   "P2: 721.5377 0 609.5593 44.85728 0 721.5377 172.854 0.2163791 0 0 1 0.002745884\n");
  auto r = test::run_cli("simulate --out '" + (out / "k").string() + "' --camera '" + (out / "calib.txt").string() +
                         "' --videos 1 --min-seconds 2 --max-seconds 2 --no-stats");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const fs::path v = out / "k" / "videos" / "sim0000";
  const auto cam = nlohmann::json::parse(read_file(v / "camera.json"));
  EXPECT_EQ(cam["width"], 1242);
  EXPECT_EQ(cam["height"], 375);
  EXPECT_DOUBLE_EQ(cam["fx"].get<double>(), 721.5377);
  EXPECT_DOUBLE_EQ(cam["cy"].get<double>(), 172.854);
  EXPECT_DOUBLE_EQ(cam["camera_height_m"].get<double>(), 1.65);
  const cv::Mat frame = cv::imread((v / "frames" / "000001.png").string());
  EXPECT_EQ(frame.cols, 1242);
  EXPECT_EQ(frame.rows, 375);
  for (const Track& t : read_track_store(out / "k" / "store").tracks) {
    EXPECT_EQ(t.width, 1242);
    for (const Box& b : t.boxes) EXPECT_LE(b.x2(), 1242.0 + 1e-3);  // float32 in the store
  }
  // A camera.json with a principal point outside the image is refused, naming the setting.
  test::write_text(out / "bad.json", R"({"fx": 500, "fy": 500, "cx": 900, "cy": 100, "width": 640, "height": 320})");
  r = test::run_cli("simulate --out '" + (out / "b").string() + "' --camera '" + (out / "bad.json").string() +
                    "' --videos 1 --min-seconds 2 --max-seconds 2 --no-render --no-stats");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("principal point"), std::string::npos) << r.output;
}

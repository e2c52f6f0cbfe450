// The extraction pipeline end to end on a small synthetic video: a textured car moving over a
// textured, static background, seen by a static camera; its detections in MOT text.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "fvl/core/io.hpp"
#include "fvl/core/error.hpp"
#include "fvl/data/store.hpp"
#include "fvl/perception/extract.hpp"
#include "fvl/perception/track_builder.hpp"
#include "fvl/pipeline/extract.hpp"
#include "support/test_support.hpp"

using namespace fvl;
using namespace fvl::perception;
using namespace fvl::pipeline;
using fvl::test::input_error;
namespace fs = std::filesystem;

namespace {

constexpr int kExtractW = 160, kExtractH = 96, kExtractFrames = 8;
constexpr double kSpeed = 3.0;  // car, px per frame to the right

cv::Mat noise(int w, int h, unsigned seed, double blur) {
  cv::Mat m(h, w, CV_8U);
  cv::RNG rng(seed);
  rng.fill(m, cv::RNG::UNIFORM, 0, 256);
  cv::GaussianBlur(m, m, {0, 0}, blur);
  cv::normalize(m, m, 0, 255, cv::NORM_MINMAX);
  return m;
}

Box car_box(int i) { return {40 + kSpeed * i, 50, 32, 20}; }  // i = 0-based frame index

// Writes <dir>/frames/000001.png..., detections.txt (MOT, 1-based), camera.json.
void write_video(const fs::path& dir) {
  const cv::Mat bg = noise(kExtractW, kExtractH, 1, 1.5), car = noise(32, 20, 2, 1.0);
  std::string mot;
  for (int i = 0; i < kExtractFrames; ++i) {
    cv::Mat img = bg.clone();
    const Box b = car_box(i);
    // Whole-pixel placement: x1 = 24 + 3 i.
    car.copyTo(img(cv::Rect(static_cast<int>(b.x1()), static_cast<int>(b.y1()), 32, 20)));
    fs::create_directories(dir / "frames");
    cv::imwrite((dir / "frames" / fmt::format("{:06d}.png", i + 1)).string(), img);
    mot += fmt::format("{},-1,{},{},{},{},0.9,-1,-1\n", i + 1, b.x1(), b.y1(), b.w, b.h);
  }
  test::write_text(dir / "detections.txt", mot);
  test::write_text(dir / "camera.json", R"({"fx": 100, "fy": 100, "cx": 80, "cy": 48, "fps": 10,
                                            "camera_height_m": 1.5, "pitch_deg": 0})");
}

ExtractOptions quick_options() {
  ExtractOptions o;
  o.sort.min_hits = 1;
  o.flow.dis_preset = "medium";
  return o;
}

}  // namespace

TEST(Extract, ListFramesNumbersAndGaps) {
  test::TempDir dir;
  for (int i : {0, 1, 2}) test::write_text(dir / fmt::format("img/{:06d}.png", i), "x");
  test::write_text(dir / "img/notes.txt", "not an image");
  const FrameList f = list_frames(dir / "img");
  EXPECT_EQ(f.numbers, (std::vector<int>{0, 1, 2}));
  test::write_text(dir / "gap/000001.png", "x");
  test::write_text(dir / "gap/000003.png", "x");
  EXPECT_THROW(list_frames(dir / "gap"), InputError);
  EXPECT_THROW(list_frames(dir / "none"), InputError);
}

TEST(Extract, OneVideoTracksFlowAndEgo) {
  test::TempDir dir;
  write_video(dir / "v1");
  VideoInput in{"v1", dir / "v1/frames", dir / "v1/detections.txt", std::nullopt, dir / "v1/camera.json", std::nullopt};
  const ExtractedVideo r = extract_video(in, quick_options());
  EXPECT_EQ(r.info.width, kExtractW);
  EXPECT_EQ(r.info.height, kExtractH);
  ASSERT_EQ(r.tracks.size(), 1u);
  const Track& t = r.tracks[0];
  ASSERT_EQ(t.size(), static_cast<std::size_t>(kExtractFrames));
  EXPECT_EQ(t.frames.front(), 1);
  ASSERT_TRUE(t.has_flow());
  ASSERT_TRUE(t.has_ego());
  t.validate("extract");
  // O_t, the motion from frame t-1 to t: the centre cell sits on the car, which came 3 px from the
  // left (+3 px); the corner cells of the 1.2x ROI see mostly background, static.
  for (int k = 1; k < kExtractFrames; ++k) {
    const FlowFeature& o = t.flow[k];
    EXPECT_NEAR(o[2 * 12], kSpeed, 0.6) << "centre cell u, frame " << k;
    EXPECT_NEAR(o[2 * 12 + 1], 0.0, 0.6) << "centre cell v, frame " << k;
  }
  // The first frame has no predecessor: the map of the second frame, pooled at its own box.
  EXPECT_NEAR(t.flow.front()[2 * 12], kSpeed, 1.0);
  // A static camera: the ego poses stay at the origin.
  for (const Pose2& p : t.ego) {
    EXPECT_NEAR(p.x, 0, 0.05);
    EXPECT_NEAR(p.yaw, 0, 0.01);
  }
}

TEST(Extract, OdometryFileGivesTheEgoPoses) {
  test::TempDir dir;
  write_video(dir / "v");
  std::string odo;
  for (int i = 0; i < kExtractFrames; ++i) odo += fmt::format("1 0 0 0 0 1 0 0 0 0 1 {}\n", 0.5 * i);
  test::write_text(dir / "v/odometry.txt", odo);
  VideoInput in{"v", dir / "v/frames", dir / "v/detections.txt", dir / "v/odometry.txt", std::nullopt, std::nullopt};
  const ExtractedVideo r = extract_video(in, quick_options());
  ASSERT_EQ(r.ego.size(), static_cast<std::size_t>(kExtractFrames));
  EXPECT_NEAR(r.ego.back().x, 0.5 * (kExtractFrames - 1), 1e-9);
  EXPECT_NE(r.ego_source.find("odometry"), std::string::npos);
}

TEST(Extract, ErrorsNameTheFile) {
  test::TempDir dir;
  write_video(dir / "v");
  VideoInput in{"v", dir / "v/frames", dir / "v/missing.txt", std::nullopt, std::nullopt, std::nullopt};
  try {
    extract_video(in, quick_options());
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("missing.txt"), std::string::npos);
  }
  test::write_text(dir / "v/frames/000004.png", "not a png");
  in.detections = dir / "v/detections.txt";
  try {
    extract_video(in, quick_options());
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("000004.png: cannot read"), std::string::npos);
  }
}

TEST(Extract, ManyVideosFailureIsolationAndSkipDone) {
  test::TempDir dir;
  write_video(dir / "videos/a");
  write_video(dir / "videos/b");
  write_video(dir / "videos/c");
  fs::remove(dir / "videos/b/detections.txt");  // b fails, a and c finish
  const auto videos = discover_videos(dir / "videos");
  ASSERT_EQ(videos.size(), 3u);
  EXPECT_TRUE(videos[0].camera.has_value());
  auto out = run_extraction(videos, quick_options(), dir / "store", /*jobs=*/2);
  ASSERT_EQ(out.size(), 3u);
  EXPECT_EQ(out[0].status, VideoOutcome::Done);
  EXPECT_EQ(out[1].status, VideoOutcome::Failed);
  EXPECT_NE(out[1].message.find("detections.txt"), std::string::npos);
  EXPECT_EQ(out[2].status, VideoOutcome::Done);
  const TrackSet s = read_track_store(dir / "store");
  EXPECT_EQ(s.videos.size(), 2u);
  EXPECT_EQ(s.tracks.size(), 2u);
  // Re-running skips a and c and retries b (which now has its detections back).
  fs::copy_file(dir / "videos/a/detections.txt", dir / "videos/b/detections.txt");
  out = run_extraction(videos, quick_options(), dir / "store", 1);
  EXPECT_EQ(out[0].status, VideoOutcome::Skipped);
  EXPECT_EQ(out[1].status, VideoOutcome::Done);
  EXPECT_EQ(out[2].status, VideoOutcome::Skipped);
  EXPECT_EQ(read_track_store(dir / "store").videos.size(), 3u);
}

TEST(Extract, Cli) {
  test::TempDir dir;
  write_video(dir / "v");
  auto r = test::run_cli(fmt::format("--quiet extract --frames {} --detections {} --camera {} --out {} --min-hits 1",
                                     (dir / "v/frames").string(), (dir / "v/detections.txt").string(),
                                     (dir / "v/camera.json").string(), (dir / "store").string()));
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("v "), std::string::npos) << r.output;  // named after frames/' parent
  r = test::run_cli(fmt::format("--quiet extract --frames {} --detections {} --out {}", (dir / "v/frames").string(),
                                (dir / "nope.txt").string(), (dir / "store2").string()));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("nope.txt"), std::string::npos) << r.output;
  r = test::run_cli(fmt::format("--quiet extract --frames {} --detections {} --out {} --flow raft",
                                (dir / "v/frames").string(), (dir / "v/detections.txt").string(),
                                (dir / "store3").string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.output.find("unknown flow method"), std::string::npos) << r.output;
}

TEST(Extract, ARerunWithOtherSettingsIsRefusedAndChangesNothing) {
  test::TempDir dir;
  write_video(dir / "videos/a");
  write_video(dir / "videos/b");
  auto videos = discover_videos(dir / "videos");
  const std::vector<VideoInput> first{videos[0]}, second{videos[1]};
  ExtractOptions options = quick_options();
  run_extraction(first, options, dir / "store", 1);
  ASSERT_TRUE(fs::exists(dir / "store" / "extract.json"));
  const std::string store_json = read_file(dir / "store" / "store.json");
  // The same settings add the next video; other ones would mix two pipelines in one store.
  ExtractOptions other = options;
  other.fill_gaps = options.fill_gaps + 2;
  const std::string e = input_error([&] { run_extraction(second, other, dir / "store", 1); });
  EXPECT_NE(e.find("extract.json: the store's videos were extracted with other settings (fill_gaps: "), std::string::npos)
      << e;
  EXPECT_NE(e.find("`replace`"), std::string::npos) << e;
  EXPECT_EQ(read_file(dir / "store" / "store.json"), store_json);
  other = options;
  other.flow.dis_preset = options.flow.dis_preset == "fast" ? "medium" : "fast";
  EXPECT_NE(input_error([&] { run_extraction(second, other, dir / "store", 1); }).find("(flow: "), std::string::npos);
  auto out = run_extraction(second, options, dir / "store", 1);
  EXPECT_EQ(out[0].status, VideoOutcome::Done);
  EXPECT_EQ(read_track_store(dir / "store").videos.size(), 2u);
  // --replace redoes the run's videos and records its settings.
  out = run_extraction(second, other, dir / "store", 1, /*replace=*/true);
  EXPECT_EQ(out[0].status, VideoOutcome::Done);
  EXPECT_NE(read_file(dir / "store" / "extract.json").find(flow_spec(other.flow)), std::string::npos);
}

TEST(Extract, CliOnTheSimulatorsLayout) {
  // OUT/videos/<video>/ as `fvl simulate` writes it: frames/, detections.txt, gt.txt,
  // ego_poses.txt, odometry.txt (3x4 camera-to-world, the first camera's frame), camera.json with
  // the simulator's keys, motion/ (the truth: not read by extract).
  test::TempDir dir;
  for (const char* v : {"sim0000", "sim0001"}) {
    const fs::path d = dir / "out/videos" / v;
    write_video(d);
    std::string odo, poses = "# frame yaw x z\n";
    for (int i = 0; i < kExtractFrames; ++i) {
      odo += fmt::format("1 0 0 0 0 1 0 0 0 0 1 {}\n", 0.8 * i);
      poses += fmt::format("{} 0 {} 0\n", i + 1, 0.8 * i);
    }
    test::write_text(d / "odometry.txt", odo);
    test::write_text(d / "ego_poses.txt", poses);
    test::write_text(d / "gt.txt", "1,1,24,40,32,20,1,3,1\n");
    test::write_text(d / "camera.json", R"({"camera_height_m": 1.4, "cx": 80.0, "cy": 48.0, "fps": 10.0,
        "fx": 100.0, "fy": 100.0, "height": 96, "horizontal_fov_deg": 77.3, "pitch_deg": 2.0, "width": 160})");
    test::write_text(d / "motion/000001.flo", "not read");
  }
  test::write_text(dir / "out/videos/sim0001/frames/000004.png", "broken");
  const std::string cmd = fmt::format("--quiet extract --videos {} --out {} --min-hits 1 --jobs 2",
                                      (dir / "out/videos").string(), (dir / "store").string());
  auto r = test::run_cli(cmd);
  EXPECT_EQ(r.exit_code, 2) << r.output;  // one video failed: reported, and the run says so
  EXPECT_NE(r.output.find("sim0001"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("000004.png"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("1 extracted"), std::string::npos) << r.output;
  TrackSet s = read_track_store(dir / "store");
  ASSERT_EQ(s.videos.size(), 1u);
  EXPECT_EQ(s.videos[0].name, "sim0000");
  ASSERT_EQ(s.tracks.size(), 1u);
  ASSERT_TRUE(s.tracks[0].has_ego());
  // From odometry.txt: the camera moved along its axis, pitched 2 degrees down from the road.
  EXPECT_NEAR(s.tracks[0].ego.back().x, 0.8 * (kExtractFrames - 1) * std::cos(2 * M_PI / 180), 1e-6);

  // Fixed, the re-run extracts only sim0001.
  fs::copy_file(dir / "out/videos/sim0000/frames/000004.png", dir / "out/videos/sim0001/frames/000004.png",
                fs::copy_options::overwrite_existing);
  r = test::run_cli(cmd);
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("1 extracted, 1 already in"), std::string::npos) << r.output;
  s = read_track_store(dir / "store");
  EXPECT_EQ(s.videos.size(), 2u);
}

TEST(Extract, ShortGapsAreInterpolatedLongOnesKept) {
  Trajectory t{7, {1, 2, 4, 8, 9}, {{10, 20, 4, 8}, {12, 20, 4, 8}, {16, 24, 8, 8}, {30, 0, 2, 2}, {31, 0, 2, 2}}};
  const auto flags = fill_track_gaps(t, 2);
  // Frame 3 (one missed) is filled half-way; frames 5..7 (three missed) stay a gap.
  EXPECT_EQ(t.frames, (std::vector<int>{1, 2, 3, 4, 8, 9}));
  // The filled box knows frame 4: it is flagged, so that no window ends at it (data/window.hpp).
  EXPECT_EQ(flags, (std::vector<std::uint8_t>{0, 0, 1, 0, 0, 0}));
  ASSERT_EQ(t.boxes.size(), 6u);
  EXPECT_DOUBLE_EQ(t.boxes[2].cx, 14);
  EXPECT_DOUBLE_EQ(t.boxes[2].cy, 22);
  EXPECT_DOUBLE_EQ(t.boxes[2].w, 6);
  EXPECT_DOUBLE_EQ(t.boxes[2].h, 8);
  EXPECT_EQ(t.id, 7);
  Trajectory u = t;
  fill_track_gaps(u, 0);  // 0: nothing filled
  EXPECT_EQ(u.frames, t.frames);
  EXPECT_EQ(fill_track_gaps(t, 3), (std::vector<std::uint8_t>{0, 0, 0, 0, 1, 1, 1, 0, 0}));  // frame 3 is a box now
  EXPECT_EQ(t.frames, (std::vector<int>{1, 2, 3, 4, 5, 6, 7, 8, 9}));
  EXPECT_NEAR(t.boxes[5].cx, 16 + 0.5 * (30 - 16), 1e-12);  // frame 6: half-way from 4 to 8
}

TEST(Extract, MissedDetectionsDoNotCutTheTrack) {
  test::TempDir dir;
  write_video(dir / "v");
  // Drop the detection of frame 4: SORT coasts over it and the box is interpolated back.
  std::ifstream in(dir / "v/detections.txt");
  std::string line, kept;
  while (std::getline(in, line))
    if (line.rfind("4,", 0) != 0) kept += line + "\n";
  test::write_text(dir / "v/detections.txt", kept);
  VideoInput v;
  v.name = "v";
  v.frames = dir / "v/frames";
  v.detections = dir / "v/detections.txt";
  v.camera = dir / "v/camera.json";
  ExtractOptions o = quick_options();
  o.ego = EgoSource::None;
  const ExtractedVideo got = extract_video(v, o);
  ASSERT_EQ(got.tracks.size(), 1u);
  ASSERT_EQ(got.tracks[0].frames.size(), static_cast<std::size_t>(kExtractFrames));
  // The car moves uniformly, so the interpolated box is where it was (SORT smooths the others).
  EXPECT_NEAR(got.tracks[0].boxes[3].cx, car_box(3).cx, 0.05);
  // It is flagged as interpolated: a window may read it as an earlier input, never end at it.
  ASSERT_EQ(got.tracks[0].interpolated.size(), static_cast<std::size_t>(kExtractFrames));
  for (int k = 0; k < kExtractFrames; ++k) EXPECT_EQ(got.tracks[0].is_interpolated(k), k == 3) << k;
  o.fill_gaps = 0;
  EXPECT_EQ(extract_video(v, o).tracks[0].frames.size(), static_cast<std::size_t>(kExtractFrames - 1));
}

TEST(Extract, CliSplitsByVideo) {
  test::TempDir dir;
  for (const char* v : {"a", "b", "c"}) write_video(dir / "videos" / v);
  // Default: 70% / 30% of the videos, seeded: 2 train, 1 test.
  auto r = test::run_cli(fmt::format("--quiet extract --videos {} --out {} --min-hits 1 --ego none",
                                     (dir / "videos").string(), (dir / "s1").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const TrackSet s1 = read_track_store(dir / "s1");
  int train = 0, test_videos = 0;
  for (const auto& v : s1.videos) (v.split == Split::Train ? train : test_videos)++;
  EXPECT_EQ(train, 2);
  EXPECT_EQ(test_videos, 1);
  // --split-from copies another store's split per video name; a video it lacks is an error.
  TrackSet from = s1;
  for (auto& v : from.videos) v.split = v.name == "b" ? Split::Test : Split::Train;
  write_track_store(dir / "from", from);
  r = test::run_cli(fmt::format("--quiet extract --videos {} --out {} --min-hits 1 --ego none --split-from {}",
                                (dir / "videos").string(), (dir / "s2").string(), (dir / "from").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const auto& v : read_track_store(dir / "s2").videos)
    EXPECT_EQ(v.split, v.name == "b" ? Split::Test : Split::Train) << v.name;
  write_video(dir / "videos" / "d");
  r = test::run_cli(fmt::format("--quiet extract --videos {} --out {} --min-hits 1 --ego none --split-from {}",
                                (dir / "videos").string(), (dir / "s3").string(), (dir / "from").string()));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("no video 'd'"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir / "s3" / "store.json"));
}

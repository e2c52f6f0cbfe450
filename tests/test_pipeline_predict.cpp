// `fvl predict`'s pipeline on tiny generated drives: frames by number, tracks from MOT boxes with
// ids (SORT for boxes without), ego poses, O_t by ROI pooling of a known flow field and of DIS flow
// on a translated texture, predict_drive end to end, and the live predictions against the replay
// of the store the same perception writes.
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <random>
#include <sstream>

#include <nlohmann/json.hpp>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/models/baselines.hpp"
#include "fvl/models/model.hpp"
#include "fvl/data/store.hpp"
#include "fvl/data/video_folder.hpp"
#include "fvl/perception/flow.hpp"
#include "fvl/perception/frame_source.hpp"
#include "fvl/perception/odometry.hpp"
#include "fvl/perception/roi_pool.hpp"
#include "fvl/perception/track_builder.hpp"
#include "fvl/pipeline/extract.hpp"
#include "fvl/pipeline/live_output.hpp"
#include "fvl/pipeline/predict.hpp"
#include "support/sim_video.hpp"
#include "support/test_support.hpp"

using namespace fvl;
using namespace fvl::pipeline;
namespace fs = std::filesystem;

namespace {

// The detector path's settings, where a test takes none (a named object: GCC 12 warns of a
// maybe-uninitialized string in a braced temporary passed by reference).
const perception::ExtractOptions kPerceptionDefaults;

using fvl::test::input_error;

// A smooth random texture (blurred noise), so that DIS has something to match.
cv::Mat texture(int w, int h, unsigned seed) {
  cv::Mat noise(h, w, CV_8UC1);
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 255);
  cv::Mat blurred;
  cv::GaussianBlur(noise, blurred, cv::Size(0, 0), 2.0);
  cv::normalize(blurred, blurred, 0, 255, cv::NORM_MINMAX);
  cv::Mat bgr;
  cv::cvtColor(blurred, bgr, cv::COLOR_GRAY2BGR);
  return bgr;
}

// A drive of `n` frames (1-based, 160 x 96): the scene translates 2 px right per frame; car 3
// moves right 2 px per frame over frames 1..n, car 8 left over frames 3..n-2 with frame 7 missing.
struct Drive {
  fs::path frames, gt, poses;
  int n = 0;
};

Drive make_drive(const fs::path& dir, int n) {
  Drive d;
  d.n = n;
  d.frames = dir / "drive" / "frames";
  fs::create_directories(d.frames);
  const cv::Mat big = texture(160 + 2 * n + 8, 96, 4);
  std::string gt, poses = "# frame yaw x z\n";
  for (int f = 1; f <= n; ++f) {
    cv::Mat img = big(cv::Rect(2 * n - 2 * f + 4, 0, 160, 96)).clone();  // content moves +2 px per frame
    cv::imwrite((d.frames / fmt::format("{:06d}.png", f)).string(), img);
    gt += fmt::format("{},3,{},{},{},{},1,3,1\n", f, 20 + 2 * f, 30, 24, 16);
    if (f >= 3 && f <= n - 2 && f != 7) gt += fmt::format("{},8,{},{},{},{},1,3,1\n", f, 120 - 3 * f, 50, 20, 14);
    poses += fmt::format("{} {} {} 0\n", f, 0.01 * f, 1.5 * f);
  }
  d.gt = dir / "drive" / "gt.txt";
  d.poses = dir / "drive" / "ego_poses.txt";
  test::write_text(d.gt, gt);
  test::write_text(d.poses, poses);
  return d;
}

}  // namespace

TEST(OnlinePredict, FramesAreNumberedByTheirNames) {
  test::TempDir tmp("predict");
  const cv::Mat img(8, 8, CV_8UC3, cv::Scalar(1, 2, 3));
  for (const char* name : {"000001.png", "frame_0042.jpg", "0000000010.png"}) cv::imwrite((tmp / name).string(), img);
  test::write_text(tmp / "notes.txt", "not an image");
  const auto frames = perception::list_frame_images(tmp.path());
  ASSERT_EQ(frames.size(), 3u);
  EXPECT_EQ(frames.begin()->first, 1);
  EXPECT_EQ(frames.at(42).filename().string(), "frame_0042.jpg");
  EXPECT_EQ(frames.at(10).filename().string(), "0000000010.png");
  cv::imwrite((tmp / "01.png").string(), img);
  EXPECT_NE(input_error([&] { perception::list_frame_images(tmp.path()); }).find("frame 1 twice"), std::string::npos);
  fs::remove(tmp / "01.png");
  cv::imwrite((tmp / "cover.png").string(), img);
  EXPECT_NE(input_error([&] { perception::list_frame_images(tmp.path()); }).find("cover.png: an image without a frame number"),
            std::string::npos);
  test::TempDir empty("predict");
  EXPECT_NE(input_error([&] { perception::list_frame_images(empty.path()); }).find("no images"), std::string::npos);
}

TEST(OnlinePredict, TracksNeedIds) {
  VideoInfo v{"v", 100, 50, 10, "", Split::Unassigned};
  std::vector<Detection> d{{3, 7, {10, 10, 4, 4}}, {1, 7, {8, 10, 4, 4}}, {2, 2, {30, 10, 4, 4}}, {5, 7, {14, 10, 4, 4}}};
  const auto t = tracks_from_detections(d, v, "gt.txt");
  ASSERT_EQ(t.size(), 2u);
  EXPECT_EQ(t[0].id, 2);
  EXPECT_EQ(t[1].id, 7);
  EXPECT_EQ(t[1].frames, (std::vector<int>{1, 3, 5}));  // sorted, gaps kept
  EXPECT_EQ(t[1].boxes[1].cx, 10);
  EXPECT_EQ(t[1].width, 100);
  d.push_back({4, -1, {1, 1, 2, 2}});
  const auto e = input_error([&] { tracks_from_detections(d, v, "det.txt"); });
  EXPECT_NE(e.find("det.txt: frame 4: a detection without a track id (-1)"), std::string::npos) << e;
  EXPECT_NE(e.find("need tracking"), std::string::npos) << e;
  d.back() = {3, 7, {1, 1, 2, 2}};
  EXPECT_NE(input_error([&] { tracks_from_detections(d, v, "gt.txt"); }).find("frame 3: track 7 has two boxes"),
            std::string::npos);
}

TEST(OnlinePredict, EgoPosesFile) {
  test::TempDir tmp("predict");
  test::write_text(tmp / "p.txt", "# frame yaw x z\n1 0.1 2 -3\n\n2 0.2 4.5 -3\n");
  const auto p = perception::read_ego_poses_by_frame(tmp / "p.txt");
  ASSERT_EQ(p.size(), 2u);
  EXPECT_DOUBLE_EQ(p.at(2).x, 4.5);
  EXPECT_DOUBLE_EQ(p.at(1).z, -3);
  test::write_text(tmp / "bad.txt", "# h\n1 0 0 0\n2 0 x 0\n");
  EXPECT_NE(input_error([&] { perception::read_ego_poses_by_frame(tmp / "bad.txt"); }).find("bad.txt:3: x: expected a number, got \"x\""),
            std::string::npos);
  test::write_text(tmp / "short.txt", "1 0 0\n");
  EXPECT_NE(input_error([&] { perception::read_ego_poses_by_frame(tmp / "short.txt"); }).find("short.txt:1: expected 'frame yaw x z'"),
            std::string::npos);
}

TEST(OnlinePredict, PooledFlowIsTheCellMeanOfTheField) {
  // u = x, v = 2 y - 1: linear, so each cell's mean of symmetric samples is its centre's value.
  cv::Mat flow(80, 120, CV_32FC2);
  for (int y = 0; y < flow.rows; ++y)
    for (int x = 0; x < flow.cols; ++x) flow.at<cv::Vec2f>(y, x) = {float(x), float(2 * y - 1)};
  const Box box{50, 40, 50, 25};  // x 20..80, y 25..55 after the 1.2 context: cells 12 x 6 px
  const auto o = perception::roi_pool_feature(flow, box);
  // Cell (r, c) centre in pixel-index coordinates: (20 + 12 c + 6 - 0.5, 25 + 6 r + 3 - 0.5).
  for (int r = 0; r < 5; ++r)
    for (int c = 0; c < 5; ++c) {
      EXPECT_NEAR(o[2 * (5 * r + c)], 25.5 + 12 * c, 1e-4) << r << "," << c;
      EXPECT_NEAR(o[2 * (5 * r + c) + 1], 2 * (27.5 + 6 * r) - 1, 1e-4) << r << "," << c;
    }
}

TEST(OnlinePredict, DisFlowOfATranslatedTexture) {
  test::TempDir tmp("predict");
  const Drive d = make_drive(tmp.path(), 4);
  // One box with an id at frames 1 and 4: 1 has no predecessor and reuses the pair (1, 2); 4 is
  // the pair (3, 4).
  test::write_text(tmp / "boxes.txt", "1,5,60,33,40,30,1,-1,-1\n4,5,60,33,40,30,1,-1,-1\n");
  perception::VideoInput in;
  in.name = "drive";
  in.frames = d.frames;
  in.detections = tmp / "boxes.txt";
  PerceptionOptions po;
  po.tracked_input = true;
  po.extract.ego = perception::EgoSource::None;
  for (bool concurrent : {false, true}) {
    po.concurrent = concurrent;
    LivePerception live(in, po);
    int boxes = 0;
    while (const auto p = live.next()) {
      for (const LiveTrack& t : p->tracks) {
        ASSERT_TRUE(t.flow) << "frame " << p->frame.number;
        for (int c = 0; c < 25; ++c) {
          EXPECT_NEAR((*t.flow)[2 * c], 2.0, 0.3) << c;
          EXPECT_NEAR((*t.flow)[2 * c + 1], 0.0, 0.3) << c;
        }
        ++boxes;
      }
    }
    EXPECT_EQ(boxes, 2);
  }
  test::write_text(tmp / "late.txt", "2,5,60,33,40,30,1,-1,-1\n9,5,60,33,40,30,1,-1,-1\n");
  in.detections = tmp / "late.txt";
  EXPECT_NE(input_error([&] { LivePerception live(in, po); }).find("a detection in frame 9, outside the frames 1..4"),
            std::string::npos);
}

TEST(OnlinePredict, PredictDriveDrawsEveryModelAndTheTruth) {
  test::TempDir tmp("predict");
  const Drive d = make_drive(tmp.path(), 24);
  torch::manual_seed(1);
  std::vector<std::shared_ptr<Predictor>> models{
      std::make_shared<LinearBaseline>(), std::make_shared<ConstAccelBaseline>(),
      std::make_shared<LearnedPredictor>(make_model(ModelConfig::from_cli_name("xoe", 8, 10, 10)))};
  DriveFiles files;
  files.frames = d.frames;
  files.detections = d.gt;
  files.truth = d.gt;
  PictureOptions po;
  po.out = tmp / "out";
  po.best_frames = 2;
  EXPECT_NE(input_error([&] { predict_drive(files, {models}, po, kPerceptionDefaults); }).find("`poses`: RNN-ED-XOE reads the ego-motion"),
            std::string::npos);
  files.poses = d.poses;
  const auto r = predict_drive(files, {models}, po, kPerceptionDefaults).pictures;
  EXPECT_EQ(r.frames, 24);
  // Car 3 has 10 frames from frame 10 on (15 frames); car 8's second run, 8..22, from 17 on (6).
  EXPECT_EQ(r.predictions, 3 * (15 + 6));
  EXPECT_EQ(r.pngs.size(), 24u);
  for (const auto& p : r.pngs) EXPECT_TRUE(fs::is_regular_file(p)) << p;
  const cv::Mat img = cv::imread(r.pngs.back().string());
  EXPECT_EQ(img.cols, 160);
  EXPECT_EQ(img.rows, 96);
  EXPECT_FALSE(r.video.empty());
  EXPECT_TRUE(fs::is_regular_file(r.video)) << r.video;
  EXPECT_GT(fs::file_size(r.video), 1000u);
  // The video is named after the drive folder (the parent of frames/).
  EXPECT_EQ(r.video.stem().string(), "drive");
  const std::string csv = read_file(r.csv);
  // 63 predictions x 10 steps + the header.
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 631);
  // Linear is exact on car 3's straight line: frame 10, step 1 at x = 20 + 2*11 + 12.
  EXPECT_NE(csv.find("\n10,Linear,3,10,0,1,54.00,38.00,24.00,16.00,54.00,38.00,24.00,16.00\n"), std::string::npos)
      << csv.substr(0, 400);
  // Frame 24 has no true future left: its truth columns are empty.
  EXPECT_NE(csv.find("\n24,Linear,3,24,0,1,82.00,38.00,24.00,16.00,,,,\n"), std::string::npos);
  // The showcase is the best of the best frames (best_frame_score), drawn among the PNGs.
  ASSERT_FALSE(r.best.empty());
  EXPECT_EQ(r.showcase_frame, r.best.front().first);
  EXPECT_GE(r.showcase_frame, 10);  // car 3 has every model's prediction from frame 10 on
  EXPECT_EQ(r.showcase_png.string(), r.pngs[std::size_t(r.showcase_frame - 1)].string());
}

TEST(OnlinePredict, DetectionsWithoutIdsAreTrackedBySort) {
  test::TempDir tmp("predict");
  const Drive d = make_drive(tmp.path(), 16);
  // Car 3 of the ground truth as a detector would give it: no ids.
  std::string det;
  for (int f = 1; f <= 16; ++f) det += fmt::format("{},-1,{},30,24,16,0.9,-1,-1\n", f, 20 + 2 * f);
  test::write_text(tmp / "det.txt", det);
  DriveFiles files;
  files.frames = d.frames;
  files.detections = tmp / "det.txt";
  files.truth = d.gt;
  PictureOptions po;
  po.out = tmp / "out";
  po.video = false;
  const PredictOptions linear{{std::make_shared<LinearBaseline>()}};
  const auto r = predict_drive(files, linear, po, kPerceptionDefaults).pictures;
  // One SORT trajectory (back-filled, as fvl extract keeps it); a prediction at each of its frames
  // from the 10th on.
  const auto sorted = perception::track_detections(read_detections(tmp / "det.txt"), 1, 16, {}, true);
  ASSERT_EQ(sorted.size(), 1u);
  const int first = sorted[0].frames.front(), n = static_cast<int>(sorted[0].frames.size());
  EXPECT_EQ(sorted[0].frames.back() - first + 1, n) << "no gaps";
  EXPECT_GE(n, 10);
  EXPECT_EQ(r.predictions, n - 9);
  const std::string csv = read_file(r.csv);
  EXPECT_NE(csv.find(fmt::format("\n{},Linear,{},10,0,1,", first + 9, sorted[0].id)), std::string::npos)
      << csv.substr(0, 300);
  test::write_text(tmp / "mixed.txt", "1,-1,10,10,20,10,0.9,-1,-1\n2,4,10,10,20,10,1,-1,-1\n");
  files.detections = tmp / "mixed.txt";
  const auto e = input_error([&] { predict_drive(files, linear, po, kPerceptionDefaults); });
  EXPECT_NE(e.find("mixed.txt: some boxes have track ids and some have none"), std::string::npos) << e;
  // A pose file must have every frame's pose.
  files.detections = tmp / "det.txt";
  test::write_text(tmp / "poses.txt", "# frame yaw x z\n1 0 0 0\n2 0 1 0\n");
  files.poses = tmp / "poses.txt";
  EXPECT_NE(input_error([&] { predict_drive(files, linear, po, kPerceptionDefaults); }).find("poses.txt: no ego pose for frame 3"),
            std::string::npos);
}

TEST(OnlinePredict, FromATrackStoreWithItsOwnFutureAsTruth) {
  test::TempDir tmp("predict");
  const Drive d = make_drive(tmp.path(), 24);
  // The store as fvl extract would write it: tracks with O_t and ego poses.
  TrackSet set;
  VideoInfo v;
  v.name = "drive";
  v.width = 160;
  v.height = 96;
  set.videos = {v};
  set.tracks = tracks_from_detections(read_detections(d.gt), v, d.gt.string());
  const auto poses = perception::read_ego_poses_by_frame(d.poses);
  const auto frames = perception::list_frame_images(d.frames);
  perception::FlowEstimator dis;
  for (Track& t : set.tracks)
    for (int f : t.frames) {
      t.ego.push_back(poses.at(f));
      // The map of frame f: the motion f-1 -> f (frame 1: the pair 1 -> 2).
      const int a = f > 1 ? f - 1 : 1;
      const cv::Mat flow = dis.causal_flow(cv::imread(frames.at(a).string(), cv::IMREAD_GRAYSCALE),
                                           cv::imread(frames.at(a + 1).string(), cv::IMREAD_GRAYSCALE));
      t.flow.push_back(perception::roi_pool_feature(flow, t.boxes[t.flow.size()]));
    }
  write_track_store(tmp / "store", set);

  torch::manual_seed(1);
  std::vector<std::shared_ptr<Predictor>> models{
      std::make_shared<LinearBaseline>(),
      std::make_shared<LearnedPredictor>(make_model(ModelConfig::from_cli_name("xoe", 8, 10, 10)))};
  DriveFiles files;
  files.frames = d.frames;
  files.store = tmp / "store";
  PictureOptions po;
  po.out = tmp / "out";
  po.video = false;
  po.png = false;
  po.best_frames = 3;
  const auto r = predict_drive(files, {models}, po, kPerceptionDefaults).pictures;
  EXPECT_EQ(r.predictions, 2 * (15 + 6));
  // The truth is the track's own later boxes.
  const std::string csv = read_file(r.csv);
  EXPECT_NE(csv.find("\n10,Linear,3,10,0,1,54.00,38.00,24.00,16.00,54.00,38.00,24.00,16.00\n"), std::string::npos)
      << csv.substr(0, 400);
  // Best frames: written, at least tau = 10 frames apart, each with a whole truth (frames <= 14 for car 3).
  ASSERT_FALSE(r.best.empty());
  EXPECT_LE(r.best.size(), 3u);
  for (std::size_t i = 0; i < r.best.size(); ++i) {
    EXPECT_TRUE(fs::is_regular_file(r.best[i].second)) << r.best[i].second;
    for (std::size_t j = 0; j < i; ++j) EXPECT_GE(std::abs(r.best[i].first - r.best[j].first), 10);
  }

  // Wrong uses name what is wrong.
  files.video = "nope";
  EXPECT_NE(input_error([&] { predict_drive(files, {models}, po, kPerceptionDefaults); }).find("no video 'nope' in the store"),
            std::string::npos);
  files.video.clear();
  files.detections = d.gt;
  EXPECT_NE(input_error([&] { predict_drive(files, {models}, po, kPerceptionDefaults); }).find("give no `detections` or `poses`"),
            std::string::npos);
  files.detections.clear();
  for (Track& t : set.tracks) t.ego.clear();
  write_track_store(tmp / "store", set);
  EXPECT_NE(input_error([&] { predict_drive(files, {models}, po, kPerceptionDefaults); }).find("has no ego poses in the store"),
            std::string::npos);
}

// A sampling model asked for K futures writes them beside its best guess: K x delta rows per
// prediction in samples.csv and K lists of delta boxes in the JSON lines, none for the others.
TEST(OnlinePredict, SampledFuturesGoToSamplesCsvAndTheJsonLines) {
  test::TempDir tmp("predict-samples");
  const Drive d = make_drive(tmp.path(), 24);
  torch::manual_seed(1);
  PredictOptions p;
  p.models = {std::make_shared<LinearBaseline>(),
              std::make_shared<LearnedPredictor>(make_model(ModelConfig::from_cli_name("cvae-x", 8, 10, 10)))};
  p.samples = 3;
  DriveFiles files;
  files.frames = d.frames;
  files.detections = d.gt;
  PictureOptions po;
  po.out = tmp / "out";
  po.video = false;
  JsonLines lines(tmp / "p.jsonl");
  const auto r = predict_drive(files, p, po, kPerceptionDefaults, {&lines}).pictures;
  EXPECT_EQ(r.predictions, 2 * (15 + 6));
  ASSERT_FALSE(r.samples_csv.empty());
  const std::string csv = read_file(r.samples_csv);
  EXPECT_EQ(csv.rfind("frame,model,track,sample,step,cx,cy,w,h\n", 0), 0u);
  // (15 + 6) CVAE-X predictions x 3 futures x 10 steps + the header; Linear draws none.
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 21 * 3 * 10 + 1);
  EXPECT_EQ(csv.find(",Linear,"), std::string::npos);
  EXPECT_NE(csv.find("\n10,CVAE-X,3,3,10,"), std::string::npos) << csv.substr(0, 300);
  std::istringstream jl(read_file(tmp / "p.jsonl"));
  int sampled = 0;
  for (std::string line; std::getline(jl, line);) {
    const auto frame = nlohmann::json::parse(line);
    for (const auto& t : frame.at("tracks"))
      for (const auto& [model, pred] : t.at("predictions").items()) {
        if (model == "Linear") {
          EXPECT_FALSE(pred.contains("samples"));
          continue;
        }
        ASSERT_EQ(pred.at("samples").size(), 3u);
        for (const auto& future : pred.at("samples")) EXPECT_EQ(future.size(), 10u);
        EXPECT_NE(pred.at("samples")[0], pred.at("samples")[1]) << "two futures alike";
        ++sampled;
      }
  }
  EXPECT_EQ(sampled, 21);

  // Without samples asked, no samples.csv.
  p.samples = 0;
  po.out = tmp / "none";
  EXPECT_TRUE(predict_drive(files, p, po, kPerceptionDefaults).pictures.samples_csv.empty());
  EXPECT_FALSE(fs::exists(tmp / "none" / "samples.csv"));
}

TEST(OnlinePredict, TheCliPredictsEgoMotionUnlessAskedForThePlan) {
  // A recorded drive has no plan: fvl predict feeds an -E model E predicted from the past poses
  // (constant velocity unless --ego-model is given) and says so; --ego planned is the oracle.
  test::TempDir tmp("predict-cli");
  const Drive d = make_drive(tmp.path(), 24);
  const std::string common = fmt::format("predict --frames {} --detections {} --poses {} --model {} --no-video --no-png",
                                         d.frames.string(), d.gt.string(), d.poses.string(),
                                         (test::source_dir() / "models" / "kitti" / "rnn-ed-xe.pt").string());
  auto r = test::run_cli(common + " --out " + (tmp / "auto").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("future ego-motion E: predicted from the past poses by ConstVel"), std::string::npos)
      << r.output;
  r = test::run_cli(common + " --ego planned --out " + (tmp / "planned").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("future ego-motion E: planned"), std::string::npos) << r.output;
  for (const char* run : {"auto", "planned"})
    EXPECT_NE(read_file(tmp / run / "predictions.csv").find(",RNN-ED-XE,"), std::string::npos) << run;
}

TEST(OnlinePredict, BestFrameScorePrefersNearVehiclesTheModelsDisagreeOn) {
  const cv::Size image(1000, 400);
  const auto track = [](double cx, double h, double model_dx) {
    draw::TrackScene t;
    t.past = {{cx, 200, h * 1.5, h}};
    for (int i = 1; i <= 10; ++i) {
      t.truth.push_back({cx + i, 200, h * 1.5, h});
    }
    draw::ModelBoxes m{0, t.truth, false};
    m.boxes.back().cx += model_dx;
    t.predictions = {m};
    return t;
  };
  const double far = best_frame_score({track(300, 20, 0)}, 1, 10, image);
  const double near = best_frame_score({track(300, 100, 0)}, 1, 10, image);
  const double disputed = best_frame_score({track(300, 100, 50)}, 1, 10, image);
  EXPECT_GT(near, far);
  EXPECT_GT(disputed, near);
  // Two overlapping vehicles are clutter; a future leaving the image too.
  EXPECT_LT(best_frame_score({track(300, 100, 0), track(320, 100, 0)}, 1, 10, image), 2 * near);
  EXPECT_LT(best_frame_score({track(300, 100, 0), track(995, 100, 0)}, 1, 10, image), near);
  // A track without a whole prediction does not count.
  auto partial = track(300, 100, 0);
  partial.predictions[0].warming_up = true;
  EXPECT_EQ(best_frame_score({partial}, 1, 10, image), 0.0);
}

TEST(OnlinePredict, LivePredictionsEqualTheReplayOfTheStoreOfTheSamePerception) {
  // The live pipeline (SORT with back-filling and gap filling, DIS flow, O_t) predicts each frame
  // as it comes; the store of the same perception, replayed frame by frame, must give the same
  // predictions to the digit: the live path sees nothing the store does not, and the replay
  // feeds no box before the frame that made it (a gap's boxes come with the frame that ended it).
  test::TempDir tmp("predict-live");
  const fs::path v = test::render_small_video(tmp.path(), 6);
  const VideoFolder folder{v};
  perception::VideoInput in{"video", folder.frames(), folder.detections(), std::nullopt, folder.camera(), std::nullopt};
  const ExtractedVideo x = extract_video(in, kPerceptionDefaults, nullptr);
  int filled = 0;
  for (const Track& t : x.tracks) filled += static_cast<int>(std::count(t.interpolated.begin(), t.interpolated.end(), 1));
  ASSERT_GT(filled, 0) << "the video must have gaps filled for the test to mean anything";
  TrackSet set;
  set.videos = {x.info};
  set.tracks = x.tracks;
  write_track_store(tmp / "store", set);

  torch::manual_seed(2);
  PredictOptions p;
  p.models = {std::make_shared<LinearBaseline>(), std::make_shared<ConstAccelBaseline>(),
              std::make_shared<LearnedPredictor>(make_model(ModelConfig::from_cli_name("x", 16, 10, 10))),
              std::make_shared<LearnedPredictor>(make_model(ModelConfig::from_cli_name("xo", 16, 10, 10)))};
  PictureOptions po;
  po.png = po.video = false;
  DriveFiles live;
  live.frames = folder.frames();
  live.detections = folder.detections();
  live.camera = *folder.camera();
  po.out = tmp / "live";
  JsonLines lines(tmp / "live.jsonl");
  const auto a = predict_drive(live, p, po, kPerceptionDefaults, {&lines});
  DriveFiles replay;
  replay.frames = folder.frames();
  replay.store = tmp / "store";
  po.out = tmp / "replay";
  const auto b = predict_drive(replay, p, po, kPerceptionDefaults);
  EXPECT_GT(a.pictures.predictions, 50);
  EXPECT_EQ(read_file(a.pictures.csv), read_file(b.pictures.csv));

  // The JSON Lines: one object per frame, with each prediction as in the CSV.
  std::istringstream jl(read_file(tmp / "live.jsonl"));
  int frames = 0, predictions = 0;
  for (std::string line; std::getline(jl, line); ++frames) {
    const auto j = nlohmann::json::parse(line);
    EXPECT_EQ(j.at("frame").get<int>(), frames + 1);
    EXPECT_GE(j.at("latency_ms").get<double>(), 0.0);
    for (const auto& t : j.at("tracks"))
      for (const auto& [model, pred] : t.at("predictions").items()) {
        ++predictions;
        EXPECT_EQ(pred.at("boxes").size(), 10u) << model;
      }
  }
  EXPECT_EQ(frames, a.stats.frames);
  EXPECT_EQ(predictions, a.pictures.predictions);
}

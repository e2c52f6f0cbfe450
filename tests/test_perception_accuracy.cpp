// Accuracy of flow and ego-motion against the truth: hand-computed errors, and one tiny video in
// the simulator's layout (frames, gt.txt, motion/*.flo, ego_poses.txt, odometry.txt, camera.json).
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/data/flo.hpp"
#include "fvl/perception/accuracy.hpp"
#include "fvl/perception/odometry.hpp"
#include "support/test_support.hpp"

using namespace fvl;
using namespace fvl::perception;
namespace fs = std::filesystem;

namespace {

cv::Mat constant_flow(int w, int h, float u, float v) { return cv::Mat(h, w, CV_32FC2, cv::Scalar(u, v)); }

std::string where_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no error)";
}

}  // namespace

TEST(FlowAccuracy, HandComputedErrors) {
  cv::Mat truth = constant_flow(4, 4, 1, 0), est = constant_flow(4, 4, 1, 0);
  est.at<cv::Vec2f>(0, 0) = {4, 0};   // error 3: not an outlier (Fl needs more than 3 px)
  est.at<cv::Vec2f>(3, 3) = {1, 4};   // error 4: an outlier
  truth.at<cv::Vec2f>(3, 0) = {1e10f, 0};  // unknown: skipped
  FlowErrorStats s;
  // One box covering the pixels (0..1, 0..1): pixel (0, 0) has error 3, the others 0.
  accumulate_flow_error(est, truth, {Box{1, 1, 2, 2}}, RoiGridSpec{}, s);
  EXPECT_EQ(s.frames, 1);
  EXPECT_EQ(s.pixels, 15);
  EXPECT_DOUBLE_EQ(s.epe(), 7.0 / 15);
  EXPECT_EQ(s.outliers, 1);
  EXPECT_DOUBLE_EQ(s.fl(), 1.0 / 15);
  EXPECT_EQ(s.box_pixels, 4);
  EXPECT_DOUBLE_EQ(s.box_epe(), 3.0 / 4);
  EXPECT_EQ(s.cells, 25);

  // O_t: an estimate off by (0.3, -0.4) everywhere gives 0.5 per cell; |O_t| is the truth's 1.
  FlowErrorStats t;
  accumulate_flow_error(constant_flow(8, 8, 1.3f, -0.4f), constant_flow(8, 8, 1, 0), {Box{4, 4, 4, 4}}, RoiGridSpec{}, t);
  EXPECT_NEAR(t.feature_epe(), 0.5, 1e-6);
  EXPECT_NEAR(t.feature_magnitude(), 1.0, 1e-6);
  t += s;
  EXPECT_EQ(t.frames, 2);
  EXPECT_EQ(t.cells, 50);
  EXPECT_THROW(accumulate_flow_error(constant_flow(4, 4, 0, 0), constant_flow(5, 4, 0, 0), {}, {}, s),
               std::invalid_argument);
}

TEST(EgoAccuracy, ScaleErrorPerStepAndAtTheHorizon) {
  // Truth: 1 m per frame straight ahead; estimate: 1.1 m per frame, in another world frame
  // (turned by 1 rad and shifted), which must not matter.
  std::vector<Pose2> truth, est;
  const Rot2 r = Rot2::of(1.0);
  for (int i = 0; i < 6; ++i) {
    truth.push_back({0, 1.0 * i, 0});
    double x, z;
    r.apply(1.1 * i, 0, x, z);
    est.push_back({1.0, 5 + x, -3 + z});
  }
  const EgoErrorStats s = compare_ego_motion(est, truth, 2);
  EXPECT_EQ(s.steps, 5);
  EXPECT_NEAR(s.step_trans_m(), 0.1, 1e-12);
  EXPECT_NEAR(s.step_yaw_deg(), 0, 1e-12);
  EXPECT_NEAR(s.path_m, 5, 1e-12);
  EXPECT_EQ(s.windows, 4);  // t0 = 0..3
  EXPECT_NEAR(s.horizon_pos_m(), 0.2, 1e-12);
  EXPECT_NEAR(s.horizon_pos_relative(), 0.1, 1e-12);
}

TEST(EgoAccuracy, YawErrorAccumulatesOverTheHorizon) {
  // Truth straight; the estimate turns 0.01 rad left per frame at the same speed.
  std::vector<Pose2> truth, est;
  Pose2 p;
  for (int i = 0; i < 4; ++i) {
    truth.push_back({0, double(i), 0});
    est.push_back(p);
    p = {p.yaw + 0.01, p.x + std::cos(p.yaw), p.z - std::sin(p.yaw)};
  }
  const EgoErrorStats s = compare_ego_motion(est, truth, 3);
  EXPECT_NEAR(s.step_yaw_deg(), 0.01 * 180 / std::numbers::pi, 1e-9);
  EXPECT_EQ(s.windows, 1);
  EXPECT_NEAR(s.horizon_yaw_deg(), 0.03 * 180 / std::numbers::pi, 1e-9);
  // E at +3: the estimate is at (1 + cos .01 + cos .02, -(sin .01 + sin .02)).
  const double ex = 1 + std::cos(0.01) + std::cos(0.02), ez = -(std::sin(0.01) + std::sin(0.02));
  EXPECT_NEAR(s.horizon_pos_m(), std::hypot(ex - 3, ez), 1e-12);
  EXPECT_THROW(compare_ego_motion(est, {}, 3), std::invalid_argument);
  EXPECT_THROW(compare_ego_motion(est, truth, 0), std::invalid_argument);
}

TEST(GroundPoseFile, ReadsTheSimulatorsEgoPoses) {
  test::TempDir dir;
  // A car heading west (yaw pi) at (12, -8): 1 m forward is -1 in world x; then a left turn.
  test::write_text(dir / "ego_poses.txt",
                   "# frame yaw x z\n1 3.14159265358979 12 -8\n2 3.14159265358979 11 -8\n3 3.24159265358979 10 -8\n");
  const auto raw = read_ground_pose_file(dir / "ego_poses.txt");
  ASSERT_EQ(raw.size(), 3u);
  EXPECT_DOUBLE_EQ(raw[1].x, 11);
  const auto p = read_ego_poses(dir / "ego_poses.txt", 3, 10);  // re-based on the first frame
  EXPECT_NEAR(p[0].x, 0, 1e-12);
  EXPECT_NEAR(p[1].x, 1, 1e-9);
  EXPECT_NEAR(p[1].z, 0, 1e-9);
  EXPECT_NEAR(p[2].x, 2, 1e-9);
  EXPECT_NEAR(p[2].yaw, 0.1, 1e-9);
  test::write_text(dir / "gap.txt", "1 0 0 0\n3 0 0 0\n");
  EXPECT_NE(where_of([&] { read_ground_pose_file(dir / "gap.txt"); }).find("gap.txt:2"), std::string::npos);
  test::write_text(dir / "bad.txt", "1 0 0 0\n2 0 x 0\n");
  EXPECT_NE(where_of([&] { read_ego_poses(dir / "bad.txt", 2, 10); }).find("bad.txt:2"), std::string::npos);
}

namespace {

constexpr int kW = 160, kH = 96, kFrames = 6;
constexpr double kFx = 100;

// A textured scene sliding 2 px right per frame (the true flow everywhere), with a camera that
// drives 1 m per frame straight ahead: the poses do not explain the image motion, but the flow
// truth and the pose truth are each exact, which is all the evaluation compares against.
void write_truth_video(const fs::path& dir) {
  cv::Mat big(kH, kW + 2 * kFrames, CV_8U);
  cv::RNG rng(7);
  rng.fill(big, cv::RNG::UNIFORM, 0, 256);
  cv::GaussianBlur(big, big, {0, 0}, 1.5);
  cv::normalize(big, big, 0, 255, cv::NORM_MINMAX);
  std::string gt, poses = "# frame yaw x z\n", odometry;
  for (int i = 0; i < kFrames; ++i) {
    const cv::Mat img = big(cv::Rect(2 * kFrames - 2 * i, 0, kW, kH));  // content moves +2 px
    fs::create_directories(dir / "frames");
    cv::imwrite((dir / "frames" / fmt::format("{:06d}.png", i + 1)).string(), img);
    // The true map of each frame after the first: the motion from its predecessor.
    if (i > 0) write_flo(dir / "motion" / fmt::format("{:06d}.flo", i + 1), constant_flow(kW, kH, 2, 0));
    gt += fmt::format("{},1,{},{},40,30,1,3,1\n", i + 1, 50 + 2 * i, 30);
    poses += fmt::format("{} 0 {} 0\n", i + 1, 5.0 + i);
    odometry += fmt::format("1 0 0 0 0 1 0 0 0 0 1 {}\n", double(i));  // camera z = forward
  }
  test::write_text(dir / "gt.txt", gt);
  test::write_text(dir / "ego_poses.txt", poses);
  test::write_text(dir / "odometry.txt", odometry);
  test::write_text(dir / "camera.json", fmt::format(R"({{"fx": {0}, "fy": {0}, "cx": 80, "cy": 48, "width": {1},
      "height": {2}, "fps": 10, "camera_height_m": 1.5, "pitch_deg": 0, "horizontal_fov_deg": 77.3}})",
                                                    kFx, kW, kH));
}

}  // namespace

TEST(VideoAccuracy, TinyVideoInTheSimulatorsLayout) {
  test::TempDir dir;
  write_truth_video(dir / "videos/v");
  AccuracyOptions o;
  FlowOptions far;
  far.method = FlowMethod::Farneback;
  o.flows.push_back(far);
  o.horizon = 3;
  const VideoAccuracy r = evaluate_video_accuracy(dir / "videos/v", o);
  EXPECT_EQ(r.frames, kFrames);
  ASSERT_EQ(r.flow.size(), 2u);
  for (const FlowErrorStats& f : r.flow) {
    EXPECT_EQ(f.frames, kFrames - 1);
    EXPECT_EQ(f.pixels, long(kFrames - 1) * kW * kH);
    EXPECT_LT(f.epe(), 0.5);          // a sign error would give 4
    EXPECT_LT(f.feature_epe(), 0.3);  // O_t at the box inside the image
    EXPECT_NEAR(f.feature_magnitude(), 2.0, 1e-5);
    EXPECT_GT(f.fps(), 0);
  }
  ASSERT_TRUE(r.has_vo);
  ASSERT_TRUE(r.has_odometry);
  EXPECT_EQ(r.vo.steps, kFrames - 1);
  EXPECT_EQ(r.vo.windows, kFrames - 3);
  EXPECT_TRUE(std::isfinite(r.vo.step_yaw_deg()));
  // odometry.txt (camera z forward, 1 m per frame) is the truth: no error.
  EXPECT_NEAR(r.odometry.step_trans_m(), 0, 1e-9);
  EXPECT_NEAR(r.odometry.horizon_yaw_deg(), 0, 1e-9);
  EXPECT_NEAR(r.odometry.path_m, kFrames - 1, 1e-9);

  fs::remove(dir / "videos/v/motion/000004.flo");
  EXPECT_NE(where_of([&] { evaluate_video_accuracy(dir / "videos/v", o); }).find("000004.flo"), std::string::npos);
  o.max_frames = 3;  // the maps of frames 2 and 3 only
  EXPECT_EQ(evaluate_video_accuracy(dir / "videos/v", o).flow[0].frames, 2);
}

TEST(VideoAccuracy, Cli) {
  test::TempDir dir;
  write_truth_video(dir / "videos/a");
  write_truth_video(dir / "videos/b");
  auto r = test::run_cli(fmt::format("--quiet perception-eval --videos {} --flow dis farneback --horizon 3 --json {}",
                                     (dir / "videos").string(), (dir / "e.json").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("dis-medium"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("VO klt-plane"), std::string::npos) << r.output;
  const auto j = nlohmann::json::parse(read_file(dir / "e.json"));
  EXPECT_EQ(j.at("per_video").size(), 2u);
  EXPECT_EQ(j.at("all").at("flow").at("farneback").at("pairs").get<long>(), 2L * (kFrames - 1));
  EXPECT_LT(j.at("all").at("flow").at("dis-medium").at("epe").get<double>(), 0.5);
  EXPECT_EQ(j.at("all").at("odometry").at("steps").get<long>(), 2L * (kFrames - 1));

  // A video without a true motion field (a real sequence): its flow is not measured, its
  // ego-motion is; with no motion field at all, the ego-motion table only.
  fs::remove_all(dir / "videos/b/motion");
  r = test::run_cli(fmt::format("--quiet perception-eval --videos {} --horizon 3 --vo klt-plane orb-homography --json {}",
                                (dir / "videos").string(), (dir / "e.json").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("No true motion field (motion/*.flo) in b: their flow is not measured"), std::string::npos)
      << r.output;
  auto k = nlohmann::json::parse(read_file(dir / "e.json"));
  EXPECT_EQ(k.at("all").at("flow").at("dis-medium").at("pairs").get<long>(), kFrames - 1L);
  EXPECT_EQ(k.at("all").at("vo_methods").at("orb-homography").at("steps").get<long>(), 2L * (kFrames - 1));
  EXPECT_FALSE(k.at("per_video").at("b").at("has_flow").get<bool>());
  fs::remove_all(dir / "videos/a/motion");
  r = test::run_cli(fmt::format("--quiet perception-eval --videos {} --horizon 3 --json {}", (dir / "videos").string(),
                                (dir / "e.json").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("the ego-motion table only"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("Dense flow"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("Ego-motion against the true poses"), std::string::npos) << r.output;
  k = nlohmann::json::parse(read_file(dir / "e.json"));
  EXPECT_FALSE(k.at("all").contains("flow"));
  EXPECT_EQ(k.at("all").at("vo").at("steps").get<long>(), 2L * (kFrames - 1));
  // Nothing to measure: no motion field and --no-vo.
  r = test::run_cli(fmt::format("--quiet perception-eval --videos {} --no-vo --json ''", (dir / "videos").string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.output.find("motion"), std::string::npos) << r.output;
}

TEST(VideoAccuracy, KittiOdometryLayoutWithoutMotionField) {
  // image_0/, poses.txt (12 numbers a line) and calib.txt with P0 only, as the KITTI odometry
  // sequences: the ego-motion is measured against poses.txt, the flow is not.
  test::TempDir dir;
  write_truth_video(dir / "v");
  fs::rename(dir / "v/frames", dir / "v/image_0");
  fs::remove_all(dir / "v/motion");
  fs::remove(dir / "v/gt.txt");
  fs::remove(dir / "v/ego_poses.txt");
  fs::remove(dir / "v/camera.json");
  fs::rename(dir / "v/odometry.txt", dir / "v/poses.txt");
  test::write_text(dir / "v/calib.txt", fmt::format("P0: {0} 0 80 0 0 {0} 48 0 0 0 1 0\nP1: {0} 0 80 -50 0 {0} 48 0 0 0 1 0\n", kFx));
  AccuracyOptions o;
  o.horizon = 3;
  const VideoAccuracy r = evaluate_video_accuracy(dir / "v", o);
  EXPECT_FALSE(r.has_flow);
  EXPECT_TRUE(r.flow.empty());
  ASSERT_TRUE(r.has_vo);
  EXPECT_FALSE(r.has_odometry);
  EXPECT_EQ(r.vo.steps, kFrames - 1);
  EXPECT_NEAR(r.vo.path_m, kFrames - 1, 1e-9) << "1 m per frame in poses.txt";
  ASSERT_EQ(r.vo_methods.size(), 1u);
  EXPECT_EQ(r.vo_methods[0].name, "klt-plane");
  fs::remove(dir / "v/poses.txt");
  EXPECT_NE(where_of([&] { evaluate_video_accuracy(dir / "v", o); }).find("poses.txt"), std::string::npos);
}

TEST(EgoAccuracy, DriftAndKittiSegments) {
  // 1 m a frame straight for 301 frames; the estimate 2% too long: 2% drift and 2% over every
  // 100-300 m segment (first frames every 10).
  std::vector<Pose2> truth, est;
  for (int i = 0; i <= 300; ++i) truth.push_back({0, double(i), 0}), est.push_back({0, 1.02 * i, 0});
  const EgoErrorStats s = compare_ego_motion(est, truth, 10);
  EXPECT_NEAR(s.drift_relative(), 0.02, 1e-9);
  EXPECT_EQ(s.segments, 21 + 11 + 1);  // 100 m from frames 0..200, 200 m from 0..100, 300 m from 0
  EXPECT_NEAR(s.kitti_translation_error(), 0.02, 1e-9);
  const EgoErrorStats short_video = compare_ego_motion(std::vector<Pose2>(est.begin(), est.begin() + 51),
                                                       std::vector<Pose2>(truth.begin(), truth.begin() + 51), 10);
  EXPECT_EQ(short_video.segments, 0);
  EXPECT_EQ(short_video.kitti_translation_error(), 0.0);
}

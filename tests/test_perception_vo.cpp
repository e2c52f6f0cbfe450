// Monocular visual odometry: the relative-pose core on projected synthetic points, then the whole
// VO on frames ray-traced from a textured road between two textured walls along a known path
// (every method; the road-plane scale with a pitched camera and other heights; a stop with a car
// crossing in front), `fvl vo` end to end, and the real KITTI odometry sequence 01 of the data
// folder (docs/DATA.md; skipped when absent).
#include <algorithm>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>
#include <random>

#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>

#include "fvl/core/paths.hpp"
#include "fvl/perception/accuracy.hpp"
#include "fvl/perception/flow.hpp"
#include "fvl/perception/visual_odometry.hpp"
#include "support/test_support.hpp"

using namespace fvl;
using namespace fvl::perception;
namespace fs = std::filesystem;

namespace {

constexpr double kDeg = std::numbers::pi / 180;
constexpr double kHeight = 1.5;  // camera above the road, m

Eigen::Matrix3d Ry(double a) { return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY()).toRotationMatrix(); }

// A level road (y = kHeight, camera frame y down) with walls at x = -6 and x = +6.
std::vector<Eigen::Vector3d> scene_points(unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> ux(-6, 6), uz(3, 40), uy(-3, kHeight);
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 300; ++i) pts.push_back({ux(rng), kHeight, uz(rng)});
  for (int i = 0; i < 300; ++i) pts.push_back({i % 2 ? -6.0 : 6.0, uy(rng), uz(rng)});
  return pts;
}

void project(const std::vector<Eigen::Vector3d>& world, const CameraPose& cam, const PinholeCamera& K,
             std::vector<cv::Point2f>& out, std::vector<char>& visible, std::mt19937& rng, double noise) {
  std::normal_distribution<double> n(0, noise);
  out.clear();
  visible.clear();
  for (const auto& p : world) {
    const Eigen::Vector3d c = cam.R.transpose() * (p - cam.C);
    const auto px = K.project(c.x(), c.y(), c.z(), 0.5);
    const bool in = px && (*px)[0] >= 0 && (*px)[0] < K.width && (*px)[1] >= 0 && (*px)[1] < K.height;
    visible.push_back(in);
    // Pixel-index coordinates, as OpenCV's detectors give them: continuous minus 0.5.
    out.push_back(in ? cv::Point2f(float((*px)[0] - 0.5 + n(rng)), float((*px)[1] - 0.5 + n(rng))) : cv::Point2f());
  }
}

double yaw_of(const Eigen::Matrix3d& R) { return std::atan2(-R(0, 2), R(2, 2)); }

// --- a small ray tracer for the image-level test ---------------------------------------------

double hash01(long a, long b) {
  unsigned long h = static_cast<unsigned long>(a) * 73856093UL ^ static_cast<unsigned long>(b) * 19349663UL;
  h ^= h >> 13;
  h *= 0x5bd1e995UL;
  h ^= h >> 15;
  return double(h & 0xffff) / 65535.0;
}

// Texture of random grey squares of 0.2 m with a coarser pattern over it.
double texture(double a, double b) {
  const double fine = hash01(long(std::floor(a / 0.2)), long(std::floor(b / 0.2)));
  const double coarse = hash01(long(std::floor(a / 1.1)) + 1000, long(std::floor(b / 1.1)));
  return 0.65 * fine + 0.35 * coarse;
}

cv::Mat render(const CameraPose& cam, const PinholeCamera& K) {
  cv::Mat img(K.height, K.width, CV_8U);
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; ++u) {
      double acc = 0;
      for (int s = 0; s < 9; ++s) {  // 3 x 3 supersampling of the pixel's square [u, u + 1) x [v, v + 1)
        const double x = u + (0.5 + (s % 3)) / 3, y = v + (0.5 + (s / 3)) / 3;
        const Eigen::Vector3d d = cam.R * Eigen::Vector3d((x - K.cx) / K.fx, (y - K.cy) / K.fy, 1.0);
        double t = 1e9, val = 0.1;  // sky
        if (d.y() > 1e-9) {
          const double tg = (kHeight - cam.C.y()) / d.y();
          if (tg < t) {
            t = tg;
            const Eigen::Vector3d p = cam.C + tg * d;
            val = texture(p.x(), p.z());
          }
        }
        for (double wx : {-6.0, 6.0})
          if (std::abs(d.x()) > 1e-9) {
            const double tw = (wx - cam.C.x()) / d.x();
            if (tw > 0 && tw < t) {
              t = tw;
              const Eigen::Vector3d p = cam.C + tw * d;
              val = texture(p.z() + (wx > 0 ? 500 : 0), p.y());
            }
          }
        acc += val;
      }
      img.at<unsigned char>(v, u) = static_cast<unsigned char>(std::clamp(acc / 9 * 255, 0.0, 255.0));
    }
  cv::GaussianBlur(img, img, {0, 0}, 0.7);  // the optics' blur
  return img;
}

}  // namespace

TEST(RelativeMotion, RecoversRotationDirectionAndGroundScale) {
  const PinholeCamera K = PinholeCamera::from_fov(640, 320, 80);
  const auto world = scene_points(1);
  std::mt19937 rng(2);
  const CameraPose a{Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero()};
  // 1.2 m forward while turning 3 degrees left: the heading turns to -x.
  const CameraPose b{Ry(-3 * kDeg), {-0.03, 0, 1.2}};
  std::vector<cv::Point2f> pa, pb, qa, qb;
  std::vector<char> va, vb;
  project(world, a, K, pa, va, rng, 0.3);
  project(world, b, K, pb, vb, rng, 0.3);
  for (std::size_t i = 0; i < world.size(); ++i)
    if (va[i] && vb[i]) {
      qa.push_back(pa[i]);
      qb.push_back(pb[i]);
    }
  VoOptions o;
  o.camera_height_m = kHeight;
  const RelativeMotion m = estimate_relative_motion(qa, qb, K, o);
  ASSERT_TRUE(m.ok);
  EXPECT_FALSE(m.still);
  EXPECT_NEAR(yaw_of(m.R), 3 * kDeg, 0.15 * kDeg) << "left turn, positive yaw";
  const Eigen::Vector3d dir = b.C.normalized();
  EXPECT_GT(m.t.dot(dir), std::cos(2 * kDeg));
  ASSERT_TRUE(m.ground_scale.has_value());
  EXPECT_NEAR(*m.ground_scale, b.C.norm(), 0.05 * b.C.norm());
}

TEST(RelativeMotion, StillAndTooFew) {
  const PinholeCamera K = PinholeCamera::from_fov(640, 320, 80);
  std::vector<cv::Point2f> p;
  for (int i = 0; i < 50; ++i) p.push_back({float(10 * i % 600), float(7 * i % 300)});
  VoOptions o;
  const RelativeMotion still = estimate_relative_motion(p, p, K, o);
  EXPECT_TRUE(still.ok && still.still);
  p.resize(10);
  EXPECT_FALSE(estimate_relative_motion(p, p, K, o).ok);
}

TEST(VisualOdometry, RenderedDriveWithATurnAndADarkFrame) {
  const PinholeCamera K = PinholeCamera::from_fov(320, 192, 80);
  VoOptions o;
  o.camera_height_m = kHeight;
  VisualOdometry vo(K, o);
  // 0.8 m per frame, turning left 1.5 degrees per frame from frame 4 on; frame 7 is black.
  std::vector<CameraPose> truth;
  double heading = 0;
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  const int n = 12;
  for (int i = 0; i < n; ++i) {
    if (i > 0) {
      if (i >= 4) heading += 1.5 * kDeg;
      c += Ry(-heading) * Eigen::Vector3d(0, 0, 0.8);
    }
    truth.push_back({Ry(-heading), c});
    cv::Mat frame = render(truth.back(), K);
    if (i == 7) frame.setTo(0);
    vo.add_frame(frame);
  }
  const auto& st = vo.status();
  EXPECT_EQ(st[7].kind, VoFrameStatus::Held) << "a black frame has no features";
  EXPECT_EQ(st[8].kind, VoFrameStatus::Tracked) << "recovered against frame 6";
  const auto est = vo.ground_poses();
  ASSERT_EQ(est.size(), static_cast<std::size_t>(n));
  const double true_yaw = yaw_of(truth.back().R);
  EXPECT_NEAR(est.back().yaw, true_yaw, 1.0 * kDeg);
  // Distance from the ground-plane scale.
  const double true_dist = truth.back().C.norm();
  EXPECT_NEAR(std::hypot(est.back().x, est.back().z), true_dist, 0.1 * true_dist);
  for (int i = 1; i < n; ++i) EXPECT_GT(est[i].x, est[i - 1].x) << "moving forward at frame " << i;
}

TEST(VisualOdometry, OdometryStepLengthSetsTheScale) {
  const PinholeCamera K = PinholeCamera::from_fov(320, 192, 80);
  VisualOdometry vo(K, VoOptions{});
  for (int i = 0; i < 4; ++i) {
    const CameraPose p{Eigen::Matrix3d::Identity(), {0, 0, 0.5 * i}};
    vo.add_frame(render(p, K), i > 0 ? std::optional<double>(0.5) : std::nullopt);
  }
  const auto g = vo.ground_poses();
  EXPECT_NEAR(g.back().x, 1.5, 0.03);
  EXPECT_NEAR(g.back().z, 0.0, 0.08);  // KLT measured 0.056 m sideways over 1.5 m on this 320 x 192 render
}

namespace {

// A drive of n frames at `step` m per frame, turning left 1 degree per frame from frame 4 on, the
// camera `pitch` (radians) down from level: the true poses and the frames.
struct Drive {
  std::vector<CameraPose> truth;
  std::vector<cv::Mat> frames;
};
Drive render_drive(const PinholeCamera& K, int n, double step, double pitch) {
  Drive d;
  double heading = 0;
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (int i = 0; i < n; ++i) {
    if (i > 0) {
      if (i >= 4) heading += 1.0 * kDeg;
      c += Ry(-heading) * Eigen::Vector3d(0, 0, step);
    }
    d.truth.push_back({Ry(-heading) * level_from_camera(pitch), c});
    d.frames.push_back(render(d.truth.back(), K));
  }
  return d;
}

double travelled(const std::vector<Pose2>& g) { return std::hypot(g.back().x - g.front().x, g.back().z - g.front().z); }

}  // namespace

TEST(VoMethod, NamesRoundTripAndBadNamesName) {
  for (const char* name : {"klt-plane", "klt-homography", "orb-plane", "orb-homography"})
    EXPECT_EQ(vo_method_name(parse_vo_method(name)), name);
  EXPECT_EQ(vo_method_name(VoOptions{}), "klt-plane") << "the default";
  const std::string e = test::input_error([] { parse_vo_method("sift-plane", {}, "--vo"); });
  EXPECT_NE(e.find("--vo"), std::string::npos) << e;
  EXPECT_NE(e.find("sift-plane"), std::string::npos) << e;
}

TEST(RelativeMotion, RoadPlaneFittedWithThePitch) {
  // Points on a level road seen by a camera pitched 4 degrees down: the fitted plane's normal is
  // the road's in the camera frame, and the step length from it is right when the pitch is told.
  // Told a wrong pitch (0), the road plane (drawn 30% towards the mount's normal) is still closer
  // than the first version's fixed mount normal.
  const PinholeCamera K = PinholeCamera::from_fov(640, 320, 80);
  const double pitch = 4 * kDeg;
  const Eigen::Matrix3d L = level_from_camera(pitch);
  std::vector<Eigen::Vector3d> world;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> ux(-5, 5), uz(4, 30);
  for (int i = 0; i < 400; ++i) world.push_back({ux(rng), kHeight, uz(rng)});
  for (const auto& p : scene_points(6)) if (p.y() < kHeight - 0.1) world.push_back(p);  // the walls
  const CameraPose a{L, Eigen::Vector3d::Zero()}, b{Ry(-1 * kDeg) * L, {0, 0, 1.0}};
  std::vector<cv::Point2f> pa, pb, qa, qb;
  std::vector<char> va, vb;
  project(world, a, K, pa, va, rng, 0.2);
  project(world, b, K, pb, vb, rng, 0.2);
  for (std::size_t i = 0; i < world.size(); ++i)
    if (va[i] && vb[i]) qa.push_back(pa[i]), qb.push_back(pb[i]);
  VoOptions o;
  o.camera_height_m = kHeight;
  o.pitch_rad = pitch;
  const RelativeMotion m = estimate_relative_motion(qa, qb, K, o);
  ASSERT_TRUE(m.ok && m.road_plane && m.ground_scale);
  const Eigen::Vector3d true_normal = L.transpose() * Eigen::Vector3d::UnitY();
  // Measured 0.8 degrees off (the relative pose's own error tilts the triangulated road).
  EXPECT_GT(m.road_plane->head<3>().dot(true_normal), std::cos(1.5 * kDeg)) << m.road_plane->transpose();
  EXPECT_GT(m.road_points, 100);
  EXPECT_NEAR(*m.ground_scale, 1.0, 0.06) << "the step length from the fitted plane (measured 1.047)";
  o.pitch_rad = 0;
  const RelativeMotion wrong = estimate_relative_motion(qa, qb, K, o);
  o.scale = VoScale::PairHomography;
  const RelativeMotion h = estimate_relative_motion(qa, qb, K, o);
  ASSERT_TRUE(wrong.ground_scale && h.ground_scale);
  EXPECT_GT(wrong.road_plane->head<3>().dot(true_normal), std::cos(1.5 * kDeg)) << "fitted whatever the pitch told";
  EXPECT_LT(std::abs(*wrong.ground_scale - 1.0), std::abs(*h.ground_scale - 1.0));
  EXPECT_GT(std::abs(*h.ground_scale - 1.0), 0.1);
}

TEST(VisualOdometry, RoadPlaneScaleOnARenderedDrive) {
  // A camera 1.5 m above the road, pitched 3 degrees down, 0.9 m per frame: the distance from the
  // road plane within 8% (measured -5.7% told, within 4% not told; these 320 x 192 renders have
  // 0.25 degrees a pixel, the simulator and KITTI figures are in the README), for the pitch told
  // and not told; and the same frames with a camera said to be twice as high give twice the
  // distance.
  const PinholeCamera K = PinholeCamera::from_fov(320, 192, 80);
  const Drive d = render_drive(K, 12, 0.9, 3 * kDeg);
  const double truth = d.truth.back().C.norm();
  for (const bool told : {true, false}) {
    VoOptions o;
    o.camera_height_m = kHeight;
    o.pitch_rad = told ? 3 * kDeg : 0.0;
    VisualOdometry vo(K, o);
    for (const cv::Mat& f : d.frames) vo.add_frame(f);
    EXPECT_NEAR(vo.poses().back().C.norm(), truth, 0.08 * truth) << (told ? "pitch told" : "pitch estimated");
    int from_ground = 0;
    for (const auto& s : vo.status()) from_ground += s.scale_from_ground;
    EXPECT_GE(from_ground, 9);
    if (told) {
      EXPECT_NEAR(vo.ground_poses().back().yaw, 8 * kDeg, 0.5 * kDeg);
      o.camera_height_m = 2 * kHeight;
      VisualOdometry high(K, o);
      for (const cv::Mat& f : d.frames) high.add_frame(f);
      EXPECT_NEAR(high.poses().back().C.norm() / vo.poses().back().C.norm(), 2.0, 0.02);
    }
  }
}

TEST(VisualOdometry, EveryMethodFollowsTheDrive) {
  // Loose bounds: on these small renders (0.25 degrees a pixel) the methods measured -11% (KLT)
  // to -17% (ORB, road plane) in distance and up to 0.85 degrees in yaw.
  const PinholeCamera K = PinholeCamera::from_fov(320, 192, 80);
  const Drive d = render_drive(K, 10, 0.8, 0);
  const double truth = d.truth.back().C.norm();
  for (const char* name : {"klt-plane", "klt-homography", "orb-plane", "orb-homography", "flow-plane", "flow-homography"}) {
    VoOptions o = parse_vo_method(name);
    o.camera_height_m = kHeight;
    VisualOdometry vo(K, o);
    for (const cv::Mat& f : d.frames) vo.add_frame(f);
    const auto g = vo.ground_poses();
    EXPECT_NEAR(travelled(g), truth, 0.22 * truth) << name;
    EXPECT_NEAR(g.back().yaw, 6 * kDeg, 1.2 * kDeg) << name;
    EXPECT_LT(std::abs(g.back().z), 0.15 * truth) << name;
  }
}

// --- add_frame's steps, each on its own -------------------------------------------------------

TEST(VoSteps, PredictedCornerPositionsFollowTheRoadAndTheRotation) {
  // A camera 1.5 m above a flat road, stepping 1 m forward: a road point ahead at 10 m moves
  // down in the image as the homography says; a point at the horizon stays put.
  const PinholeCamera K = PinholeCamera::from_fov(640, 320, 80);
  const double cx = K.cx - 0.5, cy = K.cy - 0.5;
  const Eigen::Vector3d n(0, 1, 0);  // the road's downward normal, camera frame (no pitch)
  const Eigen::Vector3d road(1.0, kHeight, 10.0);  // a road point 10 m ahead, 1 m right
  const cv::Point2f on_road(float(K.fx * road.x() / road.z() + cx), float(K.fy * road.y() / road.z() + cy));
  const cv::Point2f sky(float(cx + 50), float(cy - 60));
  const auto g = predict_corner_positions({on_road, sky}, K, Eigen::Matrix3d::Identity(), Eigen::Vector3d(0, 0, 1),
                                          n, kHeight, {640, 320});
  const Eigen::Vector3d q = road - Eigen::Vector3d(0, 0, 1);  // 9 m ahead after the step
  EXPECT_NEAR(g[0].x, K.fx * q.x() / q.z() + cx, 1e-3);
  EXPECT_NEAR(g[0].y, K.fy * q.y() / q.z() + cy, 1e-3);
  EXPECT_NEAR(g[1].x, sky.x, 1e-3) << "far points move with the rotation alone (none here)";
  EXPECT_NEAR(g[1].y, sky.y, 1e-3);
  // A guess outside the image keeps the corner's own position.
  const auto out = predict_corner_positions({on_road}, K, Eigen::Matrix3d::Identity(), Eigen::Vector3d(0, 0, 9.5), n,
                                            kHeight, {640, 320});
  EXPECT_EQ(out[0], on_road);
}

TEST(VoSteps, KltMatchesATranslatedTextureAndDropsWhatLeaves) {
  cv::Mat big(200, 300, CV_8U);
  cv::RNG(3).fill(big, cv::RNG::UNIFORM, 0, 255);
  cv::GaussianBlur(big, big, {0, 0}, 1.5);
  const cv::Mat a = big(cv::Rect(20, 20, 240, 160)).clone(), b = big(cv::Rect(17, 18, 240, 160)).clone();  // +3, +2 px
  std::vector<cv::Mat> pa, pb;
  cv::buildOpticalFlowPyramid(a, pa, {15, 15}, 3);
  cv::buildOpticalFlowPyramid(b, pb, {15, 15}, 3);
  std::vector<cv::Point2f> corners;
  cv::goodFeaturesToTrack(a, corners, 200, 0.01, 8);
  corners.push_back({238.5f, 80});  // leaves the image (+3 px)
  const VoMatches m = match_klt(pa, pb, corners, corners, a.size());
  ASSERT_GT(m.reference.size(), 100u);
  EXPECT_LT(m.reference.size(), corners.size());
  // Every kept match passed the forward-backward check (1 px); most are sub-pixel exact.
  std::vector<double> error;
  for (std::size_t i = 0; i < m.reference.size(); ++i) {
    const cv::Point2f d = m.current[i] - m.reference[i] - cv::Point2f(3, 2);
    EXPECT_LT(cv::norm(d), 1.0) << "match " << i;
    error.push_back(cv::norm(d));
  }
  std::nth_element(error.begin(), error.begin() + error.size() / 2, error.end());
  EXPECT_LT(error[error.size() / 2], 0.05) << "the median match error";
}

TEST(VoSteps, PointsCarriedThroughTheCausalMap) {
  // The motion t-1 -> t on frame t's grid: p - q = (4 + 0.01 x, -2) at p. A point q lands at the
  // p solving p = q + flow(p), not at q + flow(q).
  cv::Mat flow(100, 200, CV_32FC2);
  for (int y = 0; y < flow.rows; ++y)
    for (int x = 0; x < flow.cols; ++x) flow.at<cv::Vec2f>(y, x) = {4 + 0.01f * x, -2};
  std::vector<cv::Point2f> pts{{50, 50}, {198, 50}, {10, 1}};
  std::vector<unsigned char> alive;
  advance_by_flow(pts, alive, flow);
  ASSERT_EQ(alive.size(), 3u);
  EXPECT_TRUE(alive[0]);
  const double px = (50 + 4) / (1 - 0.01);  // p = q + 4 + 0.01 p
  EXPECT_NEAR(pts[0].x, px, 1e-3);
  EXPECT_NEAR(pts[0].y, 48, 1e-4);
  EXPECT_FALSE(alive[1]) << "carried out of the image";
  EXPECT_FALSE(alive[2]) << "carried above the top row";
  advance_by_flow(pts, alive, flow);  // a dead point stays dead
  EXPECT_FALSE(alive[1]);
  cv::Mat unknown(100, 200, CV_32FC2, cv::Scalar(1e10, 0));
  advance_by_flow(pts, alive, unknown);
  EXPECT_FALSE(alive[0]) << "Middlebury's unknown marker";
}

TEST(VoSteps, SpeedTrendFollowsAcceleratingCarsAndIgnoresABadPair) {
  // 1.0, 1.1, ..., 1.4 m per frame at frames 1..5, and one pair 3 times too fast: the trend is the
  // line through the good ones, at frame 5.
  std::vector<std::pair<int, double>> w{{1, 1.0}, {2, 1.1}, {3, 3.3}, {4, 1.3}, {5, 1.4}};
  EXPECT_NEAR(fit_speed_trend(w, 5), 1.4, 1e-9);
  // Few agreeing values: their mean; and never beyond the measurements' range by more than 10%.
  EXPECT_NEAR(fit_speed_trend({{4, 1.0}, {5, 1.1}}, 5), 1.05, 1e-9);
  EXPECT_NEAR(fit_speed_trend({{1, 1.0}, {2, 1.0}, {3, 1.0}, {4, 2.0}}, 9), 1.0, 1e-9);
  EXPECT_EQ(fit_speed_trend({}, 1), 0);
}

TEST(VisualOdometry, FlowTrackerWithTheCallersMapsEqualsItsOwn) {
  // The pipeline hands the VO the map it computed for O_t; without one the VO computes the same.
  const PinholeCamera K = PinholeCamera::from_fov(320, 192, 80);
  const Drive d = render_drive(K, 8, 0.8, 0);
  VoOptions o = parse_vo_method("flow-plane");
  o.camera_height_m = kHeight;
  VisualOdometry own(K, o), given(K, o);
  FlowEstimator dis;
  for (std::size_t i = 0; i < d.frames.size(); ++i) {
    own.add_frame(d.frames[i]);
    const cv::Mat map = i > 0 ? dis.causal_flow(to_gray8(d.frames[i - 1]), to_gray8(d.frames[i])) : cv::Mat();
    given.add_frame(d.frames[i], std::nullopt, i > 0 ? &map : nullptr);
  }
  for (std::size_t i = 0; i < d.frames.size(); ++i) {
    EXPECT_EQ(own.poses()[i].C, given.poses()[i].C) << i;
    EXPECT_EQ(own.poses()[i].R, given.poses()[i].R) << i;
  }
  const cv::Mat wrong(10, 10, CV_32FC2, cv::Scalar(0, 0));
  EXPECT_NE(test::input_error([&] { given.add_frame(d.frames[0], std::nullopt, &wrong); }).find("a flow map of 10 x 10"),
            std::string::npos);
}

TEST(VisualOdometry, StandstillDoesNotDriftWhileACarCrosses) {
  // Four frames driving, then eight at rest with sensor noise while a textured car crosses the
  // road region (a third of its width, 5 px a frame): the background says at rest, so the pose
  // holds still.
  const PinholeCamera K = PinholeCamera::from_fov(320, 192, 80);
  VoOptions o;
  o.camera_height_m = kHeight;
  VisualOdometry vo(K, o);
  const Drive d = render_drive(K, 4, 0.8, 0);
  for (const cv::Mat& f : d.frames) vo.add_frame(f);
  cv::Mat car(50, 110, CV_8U);
  cv::RNG rng(3);
  rng.fill(car, cv::RNG::UNIFORM, 0, 256);
  cv::GaussianBlur(car, car, {0, 0}, 1.0);
  const CameraPose at_stop = vo.poses().back();
  for (int i = 0; i < 8; ++i) {
    cv::Mat f = d.frames.back().clone();
    car.copyTo(f(cv::Rect(40 + 5 * i, 110, car.cols, car.rows)));
    cv::Mat noise(f.size(), CV_16S);
    rng.fill(noise, cv::RNG::NORMAL, 0, 2);
    cv::Mat g;
    f.convertTo(g, CV_16S);
    g += noise;
    g.convertTo(f, CV_8U);
    vo.add_frame(f);
    EXPECT_EQ(vo.status().back().kind, VoFrameStatus::Still) << "frame " << 4 + i;
  }
  EXPECT_LT((vo.poses().back().C - at_stop.C).norm(), 1e-6);
  EXPECT_LT(Eigen::AngleAxisd(vo.poses().back().R.transpose() * at_stop.R).angle(), 1e-6);
}

TEST(CliVo, WritesPosesAReaderParsesBack) {
  test::TempDir dir;
  const PinholeCamera K = PinholeCamera::from_fov(320, 192, 80);
  const Drive d = render_drive(K, 8, 0.8, 0);
  fs::create_directories(dir / "frames");
  for (std::size_t i = 0; i < d.frames.size(); ++i)
    cv::imwrite((dir / fmt::format("frames/{:06d}.png", i + 1)).string(), d.frames[i]);
  test::write_text(dir / "camera.json", fmt::format(R"({{"fx": {}, "fy": {}, "cx": {}, "cy": {}, "width": 320,
      "height": 192, "camera_height_m": {}, "pitch_deg": 0}})", K.fx, K.fy, K.cx, K.cy, kHeight));
  auto r = test::run_cli(fmt::format("--quiet vo --frames {} --camera {} --out {}", (dir / "frames").string(),
                                     (dir / "camera.json").string(), (dir / "poses.txt").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto poses = read_pose_file(dir / "poses.txt");
  ASSERT_EQ(poses.size(), d.frames.size());
  const double truth = d.truth.back().C.norm();
  EXPECT_NEAR(poses.back().C.norm(), truth, 0.2 * truth);  // measured -10.5%
  EXPECT_GT(poses.back().C.z(), 0.97 * poses.back().C.norm()) << "forward is camera z";

  r = test::run_cli(fmt::format("--quiet vo --frames {} --camera {} --out {} --ground --method orb-plane",
                                (dir / "frames").string(), (dir / "camera.json").string(), (dir / "ground.txt").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto ground = read_ground_pose_file(dir / "ground.txt");
  ASSERT_EQ(ground.size(), d.frames.size());
  EXPECT_NEAR(ground.back().x, truth, 0.25 * truth);  // measured -17%
  EXPECT_NEAR(ground.back().yaw, 4 * kDeg, 1.2 * kDeg);

  // Bad input: exit 2 naming the file or the option.
  r = test::run_cli(fmt::format("--quiet vo --frames {} --camera {} --out {}", (dir / "frames").string(),
                                (dir / "nothing.json").string(), (dir / "p.txt").string()));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("nothing.json"), std::string::npos) << r.output;
  r = test::run_cli(fmt::format("--quiet vo --frames {} --camera {} --out {} --method sift", (dir / "frames").string(),
                                (dir / "camera.json").string(), (dir / "p.txt").string()));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("--method"), std::string::npos) << r.output;
  test::write_text(dir / "bad.json", "{\"fx\": 100}");
  r = test::run_cli(fmt::format("--quiet vo --frames {} --camera {} --out {}", (dir / "frames").string(),
                                (dir / "bad.json").string(), (dir / "p.txt").string()));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("bad.json"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir / "p.txt")) << "nothing written on bad input";
}

TEST(VisualOdometryKitti, RealSequence01PositionErrorAtOneSecond) {
  // The real KITTI odometry sequence 01 (51 frames of a highway ramp, true poses, P0 calib, the
  // camera 1.65 m above the road) as perception-eval reads it: no motion field, the ego-motion
  // only. The bound is the default method's measured error with margin (README, VO methods).
  const fs::path seq = test::data_dir() / "kitti-odometry" / "01";
  if (!fs::exists(seq / "poses.txt")) GTEST_SKIP() << test::missing_data("kitti-odometry/01/poses.txt");
  AccuracyOptions o;
  const VideoAccuracy r = evaluate_video_accuracy(seq, o);
  EXPECT_FALSE(r.has_flow);
  ASSERT_TRUE(r.has_vo);
  EXPECT_EQ(r.frames, 51);
  EXPECT_EQ(r.vo.windows, 41);
  EXPECT_LT(r.vo.horizon_pos_relative(), 0.08) << "position error at +10 frames";
  EXPECT_LT(r.vo.horizon_yaw_deg(), 0.5);
  EXPECT_EQ(r.vo_held_frames, 0);
}

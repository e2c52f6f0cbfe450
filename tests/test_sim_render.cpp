// Rendering, occlusion, clipping and the true motion field of the simulator, on small images.
#include <cmath>
#include <numbers>

#include <gtest/gtest.h>
#include <opencv2/video/tracking.hpp>

#include "fvl/core/error.hpp"
#include "fvl/data/flo.hpp"
#include "fvl/geometry/roi_grid.hpp"
#include "fvl/sim/motion_field.hpp"
#include "fvl/sim/render.hpp"
#include "fvl/sim/scenario.hpp"
#include "fvl/sim/visibility.hpp"
#include "support/test_support.hpp"

using namespace fvl;
using namespace fvl::sim;

namespace {

VehicleSnapshot car(int id, double x, double y, double theta, std::array<float, 3> color = {0.7f, 0.1f, 0.1f}) {
  VehicleSnapshot v;
  v.id = id;
  v.center = {x, y};
  v.theta = theta;
  v.body.color = color;
  return v;
}

World plain_world() {
  Rng rng(1);
  World w = build_world(LayoutKind::FourWay, ControlKind::AllWayStop, rng);
  w.scenery.clear();  // no buildings: only what a test places
  return w;
}

CameraRigSpec small_rig() {
  CameraRigSpec rig;
  rig.width = 320;
  rig.height = 160;
  return rig;
}

// The camera at (-40, -1.75) heading east (on an inbound lane of the west arm... any road point).
sim::CameraPose camera_at(double x, double y = 0, double theta = 0) {
  return sim::CameraPose::make({x, y, 1.4}, theta, 0, 0);
}

}  // namespace

TEST(SimVisibility, NearerVehicleOccludesFarther) {
  const World w = plain_world();
  const PinholeCamera K = small_rig().intrinsics();
  // Both cars straight ahead on the camera axis, 12 m and 25 m away, facing away.
  std::vector<VehicleSnapshot> cars{car(1, 12, 0, 0), car(2, 25, 0, 0, {0.1f, 0.2f, 0.8f})};
  cars[1].body.kind = VehicleKind::Van;  // taller than the camera: its top shows over the car
  cars[1].body.height = 2.2;
  const Scene sc = Scene::build(w, cars, -1, camera_at(0), K, 0);
  const auto obs = observe(sc, VisibilitySpec{1, 1, 0.0, 24});
  ASSERT_EQ(obs.size(), 2u);
  EXPECT_EQ(obs[0].id, 1);
  EXPECT_NEAR(obs[0].visible, 1.0, 1e-9);
  // The far van is about half the size of the near car in the image: most of it is hidden.
  EXPECT_LT(obs[1].visible, 0.35);
  EXPECT_GT(obs[1].visible, 0.05);  // its upper part shows above the car
  // Side by side instead: both fully visible.
  const std::vector<VehicleSnapshot> apart{car(1, 12, 3, 0), car(2, 25, -4, 0)};
  const auto obs2 = observe(Scene::build(w, apart, -1, camera_at(0), K, 0), VisibilitySpec{1, 1, 0.0, 24});
  EXPECT_NEAR(obs2[0].visible, 1.0, 1e-9);
  EXPECT_NEAR(obs2[1].visible, 1.0, 1e-9);
  // The rendered pixel at the near car's centre is the near car's red, not the far car's blue.
  cv::Mat img;
  render(w, Scene::build(w, cars, -1, camera_at(0), K, 0), img);
  const auto& b = obs[0].box;
  const cv::Vec3b px = img.at<cv::Vec3b>(static_cast<int>(b.cy + 0.15 * b.h), static_cast<int>(b.cx));
  EXPECT_GT(px[2], px[0]);  // BGR: more red than blue
}

TEST(SimVisibility, ClippingAtTheImageBorder) {
  const World w = plain_world();
  const PinholeCamera K = small_rig().intrinsics();
  // A car 10 m ahead shifted left so that its box straddles the left image border.
  const double x = 10, half_fov = std::atan(0.5 * K.width / K.fx);
  const double y = x * std::tan(half_fov);  // its centre on the border
  const Scene sc = Scene::build(w, {car(1, x, y, 0)}, -1, camera_at(0), K, 0);
  const auto obs = observe(sc, VisibilitySpec{1, 1, 0.0, 40});
  ASSERT_EQ(obs.size(), 1u);
  const Observation& o = obs[0];
  EXPECT_LT(o.full.x1(), 0);
  EXPECT_GT(o.full.x2(), 0);
  EXPECT_DOUBLE_EQ(o.box.x1(), 0);  // the ground-truth box is clipped
  EXPECT_NEAR(o.box.x2(), o.full.x2(), 1e-9);
  // The visible fraction is the share inside the image (the car is not occluded); about half.
  const double inside = o.box.w / o.full.w;
  EXPECT_NEAR(o.visible, inside, 0.12);
  // Wholly outside the image: not observed at all.
  const Scene out = Scene::build(w, {car(1, 10, 12, 0)}, -1, camera_at(0), K, 0);
  EXPECT_TRUE(observe(out, VisibilitySpec{}).empty());
  // Too small: observed but not kept.
  const Scene far = Scene::build(w, {car(1, 150, 0, 0)}, -1, camera_at(0), K, 0);
  const auto far_obs = observe(far, VisibilitySpec{});
  ASSERT_EQ(far_obs.size(), 1u);
  EXPECT_FALSE(far_obs[0].kept);
}

TEST(SimMotion, StaticAndMovingPointsMatchHandComputation) {
  const World w = plain_world();
  const PinholeCamera K = small_rig().intrinsics();
  // The camera moves 1 m forward; a car 15 m ahead moves 0.8 m forward and turns 0.05 rad.
  const Scene a = Scene::build(w, {car(1, 15, 2, 0)}, -1, camera_at(0), K, 0);
  const Scene b = Scene::build(w, {car(1, 15.8, 2, 0.05)}, -1, camera_at(1), K, 0.1);
  // A road point straight ahead 8 m away (pixel below the centre): static.
  const double v_ground = K.cy + K.fy * 1.4 / 8;
  const auto m = true_motion(a, b, K.cx, v_ground);
  ASSERT_TRUE(m);
  EXPECT_NEAR((*m)[0], 0, 1e-6);
  EXPECT_NEAR((*m)[1], K.fy * 1.4 / 7 - K.fy * 1.4 / 8, 1e-6);
  // A point of the car: find the hit, move it rigidly by hand, project.
  const auto box = a.project_object(1);
  ASSERT_TRUE(box);
  const double u = box->cx, v = box->cy;
  const Hit hit = a.cast(u, v);
  ASSERT_EQ(hit.kind, Hit::Box);
  const double lx = hit.point.x - 15, ly = hit.point.y - 2;
  const Vec3 moved{15.8 + lx * std::cos(0.05) - ly * std::sin(0.05), 2 + lx * std::sin(0.05) + ly * std::cos(0.05),
                   hit.point.z};
  const Vec3 q = b.camera.to_camera(moved);
  const auto mv = true_motion(a, b, u, v);
  ASSERT_TRUE(mv);
  EXPECT_NEAR((*mv)[0], K.fx * q.x / q.z + K.cx - u, 1e-6);
  EXPECT_NEAR((*mv)[1], K.fy * q.y / q.z + K.cy - v, 1e-6);
  // The flow feature O_t of frame b (data/track.hpp: the motion a -> b on b's grid) is the
  // per-cell mean, at the ROI sample points of b's box, of p - q, q where frame a saw the point.
  const auto box_b = b.project_object(1);
  ASSERT_TRUE(box_b);
  const FlowFeature f = flow_feature(a, b, *box_b);
  const auto pts = roi_sample_points(*box_b, RoiGridSpec{}, K.width, K.height);
  double su = 0, sv = 0;
  for (int k = 0; k < 4; ++k) {
    const auto mk = true_motion(b, a, pts[static_cast<std::size_t>(12 * 4 + k)][0] + 0.5,
                                pts[static_cast<std::size_t>(12 * 4 + k)][1] + 0.5);
    su -= (*mk)[0];
    sv -= (*mk)[1];
  }
  EXPECT_NEAR(f[24], su / 4, 1e-5);  // centre cell (2, 2)
  EXPECT_NEAR(f[25], sv / 4, 1e-5);
}

TEST(SimMotion, FloFilesRoundTrip) {
  test::TempDir dir("sim-flo");
  cv::Mat flow(3, 4, CV_32FC2, cv::Vec2f(1.5f, -2.0f));
  flow.at<cv::Vec2f>(1, 2) = {std::numeric_limits<float>::quiet_NaN(), 0};
  write_flo(dir / "a.flo", flow);
  const cv::Mat back = read_flo(dir / "a.flo");
  ASSERT_EQ(back.rows, 3);
  ASSERT_EQ(back.cols, 4);
  EXPECT_FLOAT_EQ(back.at<cv::Vec2f>(0, 0)[0], 1.5f);
  EXPECT_FLOAT_EQ(back.at<cv::Vec2f>(2, 3)[1], -2.0f);
  EXPECT_FLOAT_EQ(back.at<cv::Vec2f>(1, 2)[0], 1e10f);  // unknown, Middlebury style
  test::write_text(dir / "bad.flo", std::string("PIEH") + std::string(3, '\0'));
  EXPECT_THROW(read_flo(dir / "bad.flo"), InputError);
}

TEST(SimRender, DenseFlowRecoversTheTrueMotionOnRenderedFrames) {
  // Two consecutive frames of a simulated video, rendered at 640 x 320: OpenCV's DIS flow on them
  // agrees with the true motion field, so the textures carry enough detail for dense flow.
  ScenarioSpec spec;
  spec.min_seconds = spec.max_seconds = 3;
  spec.camera.width = 640;
  spec.camera.height = 320;
  const SimulatedVideo video = simulate_video(spec, 5, 1);
  const PinholeCamera K = spec.camera.intrinsics();
  auto scene = [&](int k) {
    const FrameRecord& f = video.frames[static_cast<std::size_t>(k)];
    return Scene::build(video.world, f.vehicles, video.ego_id, f.camera, K, f.time);
  };
  const int k = 15;
  const Scene a = scene(k), b = scene(k + 1);
  cv::Mat ia, ib, ga, gb, flow;
  render(video.world, a, ia);
  render(video.world, b, ib);
  cv::cvtColor(ia, ga, cv::COLOR_BGR2GRAY);
  cv::cvtColor(ib, gb, cv::COLOR_BGR2GRAY);
  // The map O_t reads (data/track.hpp): flow from frame b back to frame a, negated.
  auto dis = cv::DISOpticalFlow::create(cv::DISOpticalFlow::PRESET_MEDIUM);
  dis->calc(gb, ga, flow);
  flow *= -1.0;
  const cv::Mat truth = dense_motion(a, b);
  std::vector<double> err;
  double mean_motion = 0;
  for (int y = 8; y < K.height - 8; y += 4)
    for (int x = 8; x < K.width - 8; x += 4) {
      const cv::Vec2f t = truth.at<cv::Vec2f>(y, x), e = flow.at<cv::Vec2f>(y, x);
      if (!std::isfinite(t[0]) || std::hypot(t[0], t[1]) > 30) continue;
      err.push_back(std::hypot(t[0] - e[0], t[1] - e[1]));
      mean_motion += std::hypot(t[0], t[1]);
    }
  ASSERT_GT(err.size(), 1000u);
  mean_motion /= err.size();
  std::sort(err.begin(), err.end());
  const double median = err[err.size() / 2];
  std::printf("true motion %.2f px/frame on average; DIS end-point error median %.3f px, p75 %.3f px\n",
              mean_motion, median, err[err.size() * 3 / 4]);
  EXPECT_LT(median, 0.5);
  EXPECT_LT(err[err.size() * 3 / 4], 1.5);
}

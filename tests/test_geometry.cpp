// Boxes, IoU and the paper's planned ego-motion composition, against hand-worked values.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "fvl/geometry/box.hpp"
#include "fvl/geometry/camera.hpp"
#include "fvl/geometry/ego_motion.hpp"

namespace fvl {
namespace {

using std::numbers::pi;

TEST(Box, CornersRoundTrip) {
  const Box b = Box::from_corners(10, 20, 50, 100);
  EXPECT_DOUBLE_EQ(b.cx, 30);
  EXPECT_DOUBLE_EQ(b.cy, 60);
  EXPECT_DOUBLE_EQ(b.w, 40);
  EXPECT_DOUBLE_EQ(b.h, 80);
  const auto c = b.corners();
  EXPECT_DOUBLE_EQ(c[0], 10);
  EXPECT_DOUBLE_EQ(c[1], 20);
  EXPECT_DOUBLE_EQ(c[2], 50);
  EXPECT_DOUBLE_EQ(c[3], 100);
  EXPECT_DOUBLE_EQ(b.area(), 3200);
}

TEST(Box, IouHandWorked) {
  // [0,10]x[0,10] and [5,15]x[0,10]: intersection 50, union 150.
  EXPECT_DOUBLE_EQ(iou(Box::from_corners(0, 0, 10, 10), Box::from_corners(5, 0, 15, 10)), 1.0 / 3.0);
  const Box a = Box::from_corners(0, 0, 10, 10);
  EXPECT_DOUBLE_EQ(iou(a, a), 1.0);
  // Contained: 4 / 100.
  EXPECT_DOUBLE_EQ(iou(a, Box::from_corners(2, 2, 4, 4)), 0.04);
}

TEST(Box, IouDisjointTouchingAndZeroArea) {
  const Box a = Box::from_corners(0, 0, 10, 10);
  EXPECT_EQ(iou(a, Box::from_corners(20, 20, 30, 30)), 0.0);
  EXPECT_EQ(iou(a, Box::from_corners(10, 0, 20, 10)), 0.0);  // shares an edge only
  EXPECT_EQ(iou(a, Box::from_corners(5, 5, 5, 8)), 0.0);     // zero width
  EXPECT_EQ(iou(Box{}, Box{}), 0.0);
  EXPECT_EQ(iou(a, Box{5, 5, -2, 3}), 0.0);  // negative size counts as empty
}

TEST(Box, ClippedToImage) {
  const Box b = Box::from_corners(-10, 5, 30, 120).clipped(100, 100);
  EXPECT_DOUBLE_EQ(b.x1(), 0);
  EXPECT_DOUBLE_EQ(b.y1(), 5);
  EXPECT_DOUBLE_EQ(b.x2(), 30);
  EXPECT_DOUBLE_EQ(b.y2(), 100);
  EXPECT_EQ(Box::from_corners(200, 200, 300, 300).clipped(100, 100).area(), 0.0);
}

TEST(EgoMotion, StraightDrive) {
  // 1 m per frame along +x, heading 0.
  std::vector<Pose2> poses;
  for (int i = 0; i <= 3; ++i) poses.push_back({0, 1.0 * i, 0});
  const auto e = planned_ego_motion(poses);
  ASSERT_EQ(e.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(e[i].yaw, 0, 1e-12);
    EXPECT_NEAR(e[i].x, i + 1.0, 1e-12);
    EXPECT_NEAR(e[i].z, 0, 1e-12);
  }
}

TEST(EgoMotion, QuarterLeftTurnInTwoSteps) {
  // Each step: advance 1 m, then turn left 45 degrees. After step 1 the car is at x=1 heading
  // 45 deg left; step 2 moves 1 m along that heading, to x = 1 + cos45, z = -sin45 (left is -z).
  const std::vector<Pose2> steps = {{pi / 4, 1, 0}, {pi / 4, 1, 0}};
  const auto e = compose_planned_ego_motion(steps);
  ASSERT_EQ(e.size(), 2u);
  EXPECT_NEAR(e[0].yaw, pi / 4, 1e-12);
  EXPECT_NEAR(e[0].x, 1, 1e-12);
  EXPECT_NEAR(e[0].z, 0, 1e-12);
  EXPECT_NEAR(e[1].yaw, pi / 2, 1e-12);
  EXPECT_NEAR(e[1].x, 1 + std::sqrt(0.5), 1e-12);
  EXPECT_NEAR(e[1].z, -std::sqrt(0.5), 1e-12);
}

TEST(EgoMotion, RightTurnCircleFromWorldPoses) {
  // A right turn on a circle of radius 10 m whose centre is to the car's right (+z), starting at
  // world heading 0.3 rad: in the frame at t0 the car ends at the chord's end points.
  const double r = 10, yaw0 = 0.3, step = -0.1;  // yaw decreases: turning right
  std::vector<Pose2> poses;
  for (int i = 0; i <= 10; ++i) {
    const double a = i * step;  // heading change so far
    // In the t0 frame: x = r sin(-a), z = r (1 - cos a) (to the right).
    const double lx = r * std::sin(-a), lz = r * (1 - std::cos(a));
    double wx, wz;
    Rot2::of(yaw0).apply(lx, lz, wx, wz);
    poses.push_back({yaw0 + a, 5 + wx, -7 + wz});
  }
  const auto e = planned_ego_motion(poses);
  ASSERT_EQ(e.size(), 10u);
  for (int i = 1; i <= 10; ++i) {
    const double a = i * step;
    EXPECT_NEAR(e[i - 1].yaw, a, 1e-9);
    EXPECT_NEAR(e[i - 1].x, r * std::sin(-a), 1e-9);
    EXPECT_NEAR(e[i - 1].z, r * (1 - std::cos(a)), 1e-9);
  }
}

TEST(EgoMotion, YawIsContinuousThroughFullTurn) {
  std::vector<Pose2> steps(8, Pose2{pi / 2, 0, 0});
  const auto e = compose_planned_ego_motion(steps);
  EXPECT_NEAR(e.back().yaw, 4 * pi, 1e-12);
  EXPECT_NEAR(wrap_angle(3 * pi / 2), -pi / 2, 1e-12);
  EXPECT_NEAR(wrap_angle(-pi), pi, 1e-12);
}

TEST(Camera, ProjectsHandComputedPoints) {
  const PinholeCamera cam = PinholeCamera::from_fov(1280, 640, 90.0);
  EXPECT_NEAR(cam.fx, 640.0, 1e-9);
  const auto p = cam.project(1.0, 0.5, 2.0);
  ASSERT_TRUE(p.has_value());
  EXPECT_NEAR((*p)[0], 640 + 640 * 0.5, 1e-9);
  EXPECT_NEAR((*p)[1], 320 + 640 * 0.25, 1e-9);
  EXPECT_FALSE(cam.project(0, 0, -1).has_value());
  EXPECT_NEAR(cam.horizontal_fov_deg(), 90.0, 1e-9);
}

}  // namespace
}  // namespace fvl

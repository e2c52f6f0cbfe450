// Camera rig of the simulator: projection of hand-computed points, the paper's pose convention,
// the KITTI-style odometry matrices, box projection with near-plane clipping.
#include <cmath>
#include <numbers>

#include <gtest/gtest.h>

#include "fvl/geometry/ego_motion.hpp"
#include "fvl/sim/camera_rig.hpp"
#include "fvl/sim/scene.hpp"

using namespace fvl;
using namespace fvl::sim;

namespace {
using std::numbers::pi;
const double kF = 640.0 / std::tan(32.5 * pi / 180);  // 1280 px over 65 degrees

std::array<double, 2> project(const sim::CameraPose& c, const PinholeCamera& K, Vec3 p) {
  const Vec3 q = c.to_camera(p);
  return {K.fx * q.x / q.z + K.cx, K.fy * q.y / q.z + K.cy};
}
}  // namespace

TEST(SimCamera, DefaultRigIntrinsics) {
  const PinholeCamera K = CameraRigSpec{}.intrinsics();
  EXPECT_EQ(K.width, 1280);
  EXPECT_EQ(K.height, 640);
  EXPECT_NEAR(K.fx, kF, 1e-9);
  EXPECT_NEAR(K.fx, 1004.60, 0.01);
  EXPECT_NEAR(K.fy, K.fx, 1e-12);
  EXPECT_DOUBLE_EQ(K.cx, 640);
  EXPECT_DOUBLE_EQ(K.cy, 320);
}

TEST(SimCamera, LevelCameraProjectsHandComputedPoints) {
  const PinholeCamera K = CameraRigSpec{}.intrinsics();
  const sim::CameraPose c = sim::CameraPose::make({0, 0, 1.4}, 0, 0, 0);  // heading east
  // 10 m ahead on the road: straight below the principal point by f * 1.4 / 10.
  auto p = project(c, K, {10, 0, 0});
  EXPECT_NEAR(p[0], 640, 1e-9);
  EXPECT_NEAR(p[1], 320 + kF * 0.14, 1e-9);
  // 2 m to the left (north) at camera height, 10 m ahead: left of centre by f * 0.2.
  p = project(c, K, {10, 2, 1.4});
  EXPECT_NEAR(p[0], 640 - kF * 0.2, 1e-9);
  EXPECT_NEAR(p[1], 320, 1e-9);
  // Camera frame axes: x right, y down, z forward.
  const Vec3 q = c.to_camera({5, -1, 2.4});
  EXPECT_NEAR(q.x, 1, 1e-12);
  EXPECT_NEAR(q.y, -1, 1e-12);
  EXPECT_NEAR(q.z, 5, 1e-12);
}

TEST(SimCamera, HeadingAndPitch) {
  const PinholeCamera K = CameraRigSpec{}.intrinsics();
  // Heading north: a point 20 m north is straight ahead.
  const sim::CameraPose north = sim::CameraPose::make({3, 4, 1.4}, pi / 2, 0, 0);
  auto p = project(north, K, {3, 24, 1.4});
  EXPECT_NEAR(p[0], 640, 1e-9);
  EXPECT_NEAR(p[1], 320, 1e-9);
  // East of the camera is to its right.
  EXPECT_GT(project(north, K, {5, 24, 1.4})[0], 640);
  // Pitched down by 3 degrees: the point on the tilted optical axis is the principal point, and
  // a level point ahead moves up by f tan(3 deg).
  const double pitch = 3 * pi / 180;
  const sim::CameraPose down = sim::CameraPose::make({0, 0, 1.4}, 0, pitch, 0);
  p = project(down, K, {20 * std::cos(pitch), 0, 1.4 - 20 * std::sin(pitch)});
  EXPECT_NEAR(p[0], 640, 1e-9);
  EXPECT_NEAR(p[1], 320, 1e-9);
  p = project(down, K, {50, 0, 1.4});
  EXPECT_NEAR(p[1], 320 - kF * std::tan(pitch), 1e-9);
}

TEST(SimCamera, PaperPoseConvention) {
  // Heading east is yaw 0; north of the junction is negative z (z points right of an east-heading car).
  const sim::CameraPose east = sim::CameraPose::make({3, 4, 1.4}, 0, 0, 0);
  const Pose2 p = east.pose2();
  EXPECT_DOUBLE_EQ(p.yaw, 0);
  EXPECT_DOUBLE_EQ(p.x, 3);
  EXPECT_DOUBLE_EQ(p.z, -4);
  // A car heading north that moves 1 m ahead and 1 m to its left (west): in its own frame that is
  // x = 1 forward, z = -1 (left), and a left turn is a positive yaw.
  const Pose2 a = sim::CameraPose::make({0, 0, 1.4}, pi / 2, 0, 0).pose2();
  const Pose2 b = sim::CameraPose::make({-1, 1, 1.4}, pi / 2 + 0.2, 0, 0).pose2();
  const Pose2 rel = relative_motion(a, b);
  EXPECT_NEAR(rel.x, 1, 1e-12);
  EXPECT_NEAR(rel.z, -1, 1e-12);
  EXPECT_NEAR(rel.yaw, 0.2, 1e-12);
}

TEST(SimCamera, OdometryIsKittiStyle) {
  const double pitch = 2 * pi / 180;
  const sim::CameraPose first = sim::CameraPose::make({10, 5, 1.4}, pi / 2, pitch, 0);
  const auto id = odometry_matrix(first, first);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 4; ++j) EXPECT_NEAR(id[static_cast<std::size_t>(i * 4 + j)], i == j ? 1 : 0, 1e-12);
  // 5 m straight ahead (north): in the first camera's frame that is mostly +z, and up (-y) by
  // 5 sin(pitch) since that camera looks slightly down.
  const sim::CameraPose later = sim::CameraPose::make({10, 10, 1.4}, pi / 2, pitch, 0);
  const auto m = odometry_matrix(first, later);
  EXPECT_NEAR(m[3], 0, 1e-12);
  EXPECT_NEAR(m[7], -5 * std::sin(pitch), 1e-12);
  EXPECT_NEAR(m[11], 5 * std::cos(pitch), 1e-12);
  // Turned left by 90 degrees: the new camera's forward axis (third column) points to the first
  // camera's left (-x).
  const sim::CameraPose turned = sim::CameraPose::make({10, 5, 1.4}, pi, 0, 0);
  const auto r = odometry_matrix(sim::CameraPose::make({10, 5, 1.4}, pi / 2, 0, 0), turned);
  EXPECT_NEAR(r[2], -1, 1e-12);
  EXPECT_NEAR(r[6], 0, 1e-12);
  EXPECT_NEAR(r[10], 0, 1e-12);
}

TEST(SimCamera, BoxProjectionAndNearPlaneClipping) {
  Scene sc;
  sc.intrinsics = CameraRigSpec{}.intrinsics();
  sc.camera = sim::CameraPose::make({0, 0, 1.4}, 0, 0, 0);
  // A 4 x 2 x 1.5 m box whose near face is 10 m ahead, centred on the axis, on the ground.
  SceneBox b;
  b.center = {12, 0, 0.75};
  b.hx = 2;
  b.hy = 1;
  b.hz = 0.75;
  const auto box = sc.project(b);
  ASSERT_TRUE(box);
  EXPECT_NEAR(box->x1(), 640 - kF * 1 / 10, 1e-9);  // near face, left edge
  EXPECT_NEAR(box->x2(), 640 + kF * 1 / 10, 1e-9);
  EXPECT_NEAR(box->y1(), 320 - kF * 0.1 / 10, 1e-9);  // top edge, 0.1 m above the camera, near face
  EXPECT_NEAR(box->y2(), 320 + kF * 1.4 / 10, 1e-9);  // bottom edge, near
  // A box wholly behind the camera does not project; one straddling it is clipped, not flipped.
  b.center = {-5, 0, 0.75};
  EXPECT_FALSE(sc.project(b));
  b.center = {0.5, 3, 0.75};
  const auto side = sc.project(b);
  ASSERT_TRUE(side);
  EXPECT_LT(side->x1(), 0);  // reaches off the left of the image
  EXPECT_TRUE(side->finite());
}

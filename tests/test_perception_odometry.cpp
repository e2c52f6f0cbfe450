// Camera poses to the paper's ground-plane poses, pose files, CAN integration, intrinsics.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>
#include <functional>
#include <sstream>

#include "fvl/core/error.hpp"
#include "fvl/perception/odometry.hpp"
#include "support/test_support.hpp"

using namespace fvl;
using namespace fvl::perception;

namespace {

constexpr double kDeg = std::numbers::pi / 180;

// Rotation about the camera's y axis (down): a positive angle turns the optical axis towards +x
// (right), so a left turn of psi is Ry(-psi).
Eigen::Matrix3d Ry(double a) { return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY()).toRotationMatrix(); }

CameraPose pose(const Eigen::Matrix3d& R, const Eigen::Vector3d& C) { return {R, C}; }

std::string where_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(GroundPoses, CameraTurningLeftGivesPositiveYaw) {
  const auto p = ground_poses({pose(Ry(0), {0, 0, 0}), pose(Ry(-10 * kDeg), {0, 0, 0})});
  ASSERT_EQ(p.size(), 2u);
  EXPECT_NEAR(p[1].yaw, 10 * kDeg, 1e-12);
  EXPECT_NEAR(p[1].x, 0, 1e-12);
}

TEST(GroundPoses, ForwardIsXAndRightIsZ) {
  // Forward 2 m along the optical axis (camera +z), then 1 m to the camera's right (+x).
  const auto p = ground_poses({pose(Ry(0), {0, 0, 0}), pose(Ry(0), {0, 0, 2}), pose(Ry(0), {1, 0, 2})});
  EXPECT_NEAR(p[1].x, 2, 1e-12);
  EXPECT_NEAR(p[1].z, 0, 1e-12);
  EXPECT_NEAR(p[2].x, 2, 1e-12);
  EXPECT_NEAR(p[2].z, 1, 1e-12);
  // Climbing (camera -y is up) does not show on the ground plane.
  EXPECT_NEAR(ground_poses({pose(Ry(0), {0, 0, 0}), pose(Ry(0), {0, -3, 0})})[1].x, 0, 1e-12);
}

TEST(GroundPoses, LeftTurnOnACircle) {
  // A quarter circle of radius 10 m turning left: the car ends 10 m ahead and 10 m to the left
  // (z = -10), heading +90 degrees.
  std::vector<CameraPose> cams;
  for (int i = 0; i <= 9; ++i) {
    const double a = i * 10 * kDeg;  // heading, left positive
    // Centre of the circle at the camera's left: x = -10 (camera frame at start).
    cams.push_back(pose(Ry(-a), {-10 + 10 * std::cos(a), 0, 10 * std::sin(a)}));
  }
  const auto p = ground_poses(cams);
  EXPECT_NEAR(p.back().yaw, 90 * kDeg, 1e-9);
  EXPECT_NEAR(p.back().x, 10, 1e-9);
  EXPECT_NEAR(p.back().z, -10, 1e-9);
  // The paper's composition agrees: E at t0 + 9 from the relative motions.
  const auto e = planned_ego_motion(p);
  EXPECT_NEAR(e.back().x, 10, 1e-9);
  EXPECT_NEAR(e.back().z, -10, 1e-9);
}

TEST(GroundPoses, IndependentOfTheWorldFrameAndRemovesPitch) {
  const Eigen::Matrix3d W = Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.3, 1, -0.2).normalized()).toRotationMatrix();
  const Eigen::Vector3d o(5, -2, 7);
  std::vector<CameraPose> a = {pose(Ry(0), {0, 0, 0}), pose(Ry(-5 * kDeg), {0.3, 0, 1.5})}, b;
  for (const auto& c : a) b.push_back(pose(W * c.R, W * c.C + o));
  const auto pa = ground_poses(a), pb = ground_poses(b);
  EXPECT_NEAR(pa[1].yaw, pb[1].yaw, 1e-9);
  EXPECT_NEAR(pa[1].x, pb[1].x, 1e-9);
  EXPECT_NEAR(pa[1].z, pb[1].z, 1e-9);

  // A camera looking 10 degrees down, moving 3 m along the level road: in its own frame the
  // motion is L^T (0, 0, 3), which without the pitch would read as 3 cos(10 deg) forward.
  const double pitch = 10 * kDeg;
  const Eigen::Matrix3d L = level_from_camera(pitch);
  EXPECT_NEAR((L * Eigen::Vector3d::UnitZ()).y(), std::sin(pitch), 1e-12);  // looks down
  const std::vector<CameraPose> c = {pose(Eigen::Matrix3d::Identity(), {0, 0, 0}),
                                     pose(Eigen::Matrix3d::Identity(), L.transpose() * Eigen::Vector3d(0, 0, 3))};
  EXPECT_NEAR(ground_poses(c, pitch)[1].x, 3, 1e-12);
  EXPECT_NEAR(ground_poses(c, 0)[1].x, 3 * std::cos(pitch), 1e-12);
}

TEST(PoseFile, ThreeByFourFourByFourAndTum) {
  test::TempDir dir;
  // 3x4: identity, then 2 m forward turned 90 degrees left (R = Ry(-90 deg)).
  test::write_text(dir / "kitti.txt",
                   "1 0 0 0 0 1 0 0 0 0 1 0\n"
                   "0 0 -1 0 0 1 0 0 1 0 0 2\n");
  auto poses = read_pose_file(dir / "kitti.txt");
  ASSERT_EQ(poses.size(), 2u);
  auto g = ground_poses(poses);
  EXPECT_NEAR(g[1].yaw, 90 * kDeg, 1e-12);
  EXPECT_NEAR(g[1].x, 2, 1e-12);
  test::write_text(dir / "four.txt", "1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n1 0 0 1 0 1 0 0 0 0 1 0 0 0 0 1\n");
  EXPECT_NEAR(ground_poses(read_pose_file(dir / "four.txt"))[1].z, 1, 1e-12);
  // TUM: quaternion of Ry(-90 deg) = (w, x, y, z) = (cos 45, 0, -sin 45, 0).
  const double h = std::sqrt(0.5);
  std::ostringstream tum;
  tum << "# timestamp tx ty tz qx qy qz qw\n0.0 0 0 0 0 0 0 1\n0.1 0 0 2 0 " << -h << " 0 " << h << "\n";
  test::write_text(dir / "tum.txt", tum.str());
  g = ground_poses(read_pose_file(dir / "tum.txt"));
  EXPECT_NEAR(g[1].yaw, 90 * kDeg, 1e-9);

  write_pose_file(dir / "out.txt", poses);
  const auto back = read_pose_file(dir / "out.txt");
  EXPECT_TRUE(back[1].R.isApprox(poses[1].R));
  EXPECT_TRUE(back[1].C.isApprox(poses[1].C));
}

TEST(PoseFile, ErrorsNameFileAndLine) {
  test::TempDir dir;
  test::write_text(dir / "p.txt", "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1\n");
  EXPECT_NE(where_of([&] { read_pose_file(dir / "p.txt"); }).find("p.txt:2: expected 12"), std::string::npos);
  test::write_text(dir / "q.txt", "2 0 0 0 0 1 0 0 0 0 1 0\n");
  EXPECT_NE(where_of([&] { read_pose_file(dir / "q.txt"); }).find("q.txt:1: the 3x3 part is not a rotation"),
            std::string::npos);
  test::write_text(dir / "r.txt", "1 0 0 0 0 1 0 x 0 0 1 0\n");
  EXPECT_NE(where_of([&] { read_pose_file(dir / "r.txt"); }).find("r.txt:1: expected a number, got \"x\""), std::string::npos);
}

TEST(Can, StraightAndCircle) {
  // Constant 10 m/s and 0.2 rad/s for 5 s, every 10 ms: a circle of radius 50 m turning left.
  std::vector<CanRecord> log;
  for (int i = 0; i <= 500; ++i) log.push_back({i * 0.01, 10.0, 0.2});
  const auto p = integrate_can(log, {0.0, 2.5, 5.0});
  const double R = 50, a = 0.2 * 5;
  EXPECT_NEAR(p[2].yaw, a, 1e-9);
  EXPECT_NEAR(p[2].x, R * std::sin(a), 1e-3);
  EXPECT_NEAR(p[2].z, -R * (1 - std::cos(a)), 1e-3);  // left of the start: negative z
  EXPECT_NEAR(p[1].yaw, 0.5, 1e-9);
  // Straight at 10 m/s, sampled between records.
  const auto s = integrate_can({{0, 10, 0}, {1, 10, 0}}, {0.25, 2.0});
  EXPECT_NEAR(s[0].x, 2.5, 1e-12);
  EXPECT_NEAR(s[1].x, 10, 1e-12);  // clamped to the end of the log
}

TEST(Can, CsvColumnsUnitsAndErrors) {
  test::TempDir dir;
  test::write_text(dir / "can.csv", "timestamp,speed_kmh,yaw_rate_deg,gear\n0.0,36,0,3\n0.5,36,10,3\n1.0,36,10,3\n");
  const auto r = read_can_csv(dir / "can.csv");
  ASSERT_EQ(r.size(), 3u);
  EXPECT_NEAR(r[1].speed, 10, 1e-12);
  EXPECT_NEAR(r[1].yaw_rate, 10 * kDeg, 1e-12);
  // As a video's ego poses at 10 fps: 11 frames over the 1 s log.
  const auto p = read_ego_poses(dir / "can.csv", 11, 10.0);
  ASSERT_EQ(p.size(), 11u);
  EXPECT_NEAR(p[10].yaw, 0.5 * (0 + 10 * kDeg) * 0.5 + 10 * kDeg * 0.5, 1e-9);
  EXPECT_THROW(read_ego_poses(dir / "can.csv", 30, 10.0), InputError);  // log too short

  test::write_text(dir / "nohead.csv", "time,velocity,yaw_rate\n0,1,0\n");
  EXPECT_NE(where_of([&] { read_can_csv(dir / "nohead.csv"); }).find("nohead.csv:1: the header"), std::string::npos);
  test::write_text(dir / "order.csv", "t,speed,yaw_rate\n0,1,0\n0,1,0\n");
  EXPECT_NE(where_of([&] { read_can_csv(dir / "order.csv"); }).find("order.csv:3: timestamps must increase"),
            std::string::npos);
  test::write_text(dir / "fields.csv", "t,speed,yaw_rate\n0,1,0\n1,1\n");
  EXPECT_NE(where_of([&] { read_can_csv(dir / "fields.csv"); }).find("fields.csv:3: expected 3 fields"),
            std::string::npos);
}

TEST(EgoPoses, FromAPoseFileNeedsAPosePerFrame) {
  test::TempDir dir;
  test::write_text(dir / "odo.txt", "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1 1\n1 0 0 0 0 1 0 0 0 0 1 2\n");
  const auto p = read_ego_poses(dir / "odo.txt", 3, 10);
  EXPECT_NEAR(p[2].x, 2, 1e-12);
  EXPECT_NE(where_of([&] { read_ego_poses(dir / "odo.txt", 4, 10); }).find("has 3 poses for 4 frames"),
            std::string::npos);
}

TEST(Intrinsics, DefaultAndJson) {
  const CameraInfo d = default_camera(1280, 640);
  EXPECT_NEAR(d.camera.fx, 640 / std::tan(40 * kDeg), 1e-9);
  EXPECT_EQ(d.camera.cx, 640);
  EXPECT_EQ(d.camera.cy, 320);
  EXPECT_NEAR(d.camera.horizontal_fov_deg(), kDefaultHorizontalFovDeg, 1e-9);

  test::TempDir dir;
  test::write_text(dir / "camera.json",
                   R"({"fx": 700, "fy": 710, "cx": 640, "cy": 300, "width": 1280, "height": 640, "fps": 10,
                       "camera_height_m": 1.4, "pitch_deg": 2.5})");
  const CameraInfo c = read_camera(dir / "camera.json", 1280, 640);
  EXPECT_EQ(c.camera.fy, 710);
  EXPECT_EQ(c.height_m, 1.4);
  EXPECT_EQ(c.pitch_deg, 2.5);
  EXPECT_NE(where_of([&] { read_camera(dir / "camera.json", 640, 320); }).find("camera.json:width"), std::string::npos);
  test::write_text(dir / "nofx.json", R"({"fy": 700, "cx": 1, "cy": 1})");
  EXPECT_NE(where_of([&] { read_camera(dir / "nofx.json", 0, 0); }).find("nofx.json:fx: missing"), std::string::npos);
  test::write_text(dir / "broken.json", "{\"fx\": ");
  EXPECT_NE(where_of([&] { read_camera(dir / "broken.json", 0, 0); }).find("not valid JSON"), std::string::npos);
}

namespace {

// A KITTI oxts line: lat lon alt roll pitch yaw, then the 24 velocity, acceleration and accuracy
// fields (zeros here; only the first six are read).
std::string oxts_line(double lat, double lon, double yaw) {
  std::ostringstream s;
  s.precision(15);
  s << lat << ' ' << lon << " 110 0 0 " << yaw;
  for (int i = 0; i < 24; ++i) s << " 0";
  return s.str() + "\n";
}

}  // namespace

TEST(EgoPoses, FromKittiOxtsRebasedOnTheFirstFrame) {
  // Heading north (oxts yaw pi/2, counter-clockwise from east), 10 m north while turning 0.1 rad
  // left, then 5 m west (to the left of the first heading). In the first vehicle frame: (x, z) =
  // (10, 0) then (10, -5), yaw 0.1 then 0.3.
  const double R = 6378137.0, lat0 = 49.0, lon0 = 8.4;
  const double dlat = 10 / R * 180 / std::numbers::pi;
  const double dlon = -5 / (R * std::cos(lat0 * kDeg)) * 180 / std::numbers::pi;
  const double north = std::numbers::pi / 2;
  test::TempDir dir;
  const std::string text = oxts_line(lat0, lon0, north) + oxts_line(lat0 + dlat, lon0, north + 0.1) +
                           oxts_line(lat0 + dlat, lon0 + dlon, north + 0.3);
  test::write_text(dir / "oxts/0003.txt", text);
  const auto p = read_ego_poses(dir / "oxts/0003.txt", 3, 10);
  ASSERT_EQ(p.size(), 3u);
  EXPECT_NEAR(p[0].x, 0, 1e-9);
  EXPECT_NEAR(p[0].yaw, 0, 1e-12);
  EXPECT_NEAR(p[1].x, 10, 1e-3);
  EXPECT_NEAR(p[1].z, 0, 1e-3);
  EXPECT_NEAR(p[1].yaw, 0.1, 1e-12);
  EXPECT_NEAR(p[2].x, 10, 1e-3);
  EXPECT_NEAR(p[2].z, -5, 1e-3);
  EXPECT_NEAR(p[2].yaw, 0.3, 1e-12);

  // The raw-data layout: a folder of one record per file, and a yaw crossing +-pi stays continuous.
  test::write_text(dir / "drive/oxts/data/0000000000.txt", oxts_line(lat0, lon0, 3.1));
  test::write_text(dir / "drive/oxts/data/0000000001.txt", oxts_line(lat0, lon0, -3.1));
  const auto q = read_ego_poses(dir / "drive/oxts", 2, 10);
  EXPECT_NEAR(q[1].yaw, 2 * std::numbers::pi - 6.2, 1e-12);

  EXPECT_NE(where_of([&] { read_ego_poses(dir / "oxts/0003.txt", 4, 10); }).find("has 3 poses for 4 frames"),
            std::string::npos);
}

TEST(Intrinsics, KittiCalib) {
  test::TempDir dir;
  test::write_text(dir / "calib.txt",
                   "P0: 1 0 0 0 0 1 0 0 0 0 1 0\n"
                   "P2: 721.5377 0 609.5593 44.85728 0 721.5377 172.854 0.2163791 0 0 1 0.002745884\n"
                   "R_rect 1 0 0 0 1 0 0 0 1\n");
  const CameraInfo c = read_camera(dir / "calib.txt", 1242, 375);
  EXPECT_DOUBLE_EQ(c.camera.fx, 721.5377);
  EXPECT_DOUBLE_EQ(c.camera.cx, 609.5593);
  EXPECT_DOUBLE_EQ(c.camera.cy, 172.854);
  EXPECT_EQ(c.camera.width, 1242);
  EXPECT_EQ(c.height_m, kKittiCameraHeightM);
  EXPECT_NE(c.source.find("calib.txt"), std::string::npos);
  // KITTI odometry's calib.txt has the grey camera P0 only: read when there is no P2.
  test::write_text(dir / "p0.txt", "P0: 718.856 0 607.1928 0 0 718.856 185.2157 0 0 0 1 0\n");
  EXPECT_DOUBLE_EQ(read_camera(dir / "p0.txt", 1241, 376).camera.fx, 718.856);
  test::write_text(dir / "nop2.txt", "P1: 1 0 0 0 0 1 0 0 0 0 1 0\n");
  EXPECT_NE(where_of([&] { read_camera(dir / "nop2.txt", 1242, 375); }).find("nop2.txt"), std::string::npos);

  const auto shared = test::kitti_dir() / "calib/0001.txt";
  if (std::filesystem::exists(shared)) {
    const CameraInfo k = read_camera(shared, 1242, 375);
    EXPECT_NEAR(k.camera.horizontal_fov_deg(), 81.5, 1.0);  // KITTI's colour cameras
  }
}

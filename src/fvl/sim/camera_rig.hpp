#pragma once
// The camera on the camera car: a pinhole (geometry/camera.hpp, OpenCV camera frame: x right,
// y down, z forward) at windshield height, looking along the car's heading, pitched slightly down.
// Its pose moves with the car, plus the pitch a car takes when it brakes or accelerates and a
// little road vibration.
//
// Frames: the simulator's ground frame is X east, Y north, Z up (sim/path.hpp). The camera car's
// pose in the paper's convention (x forward, z right, yaw positive left, geometry/ego_motion.hpp)
// is Pose2{yaw = theta, x = X, z = -Y} of the camera's ground point: a map seen from above with
// x to the east and z to the south, so heading east means yaw 0 and a left turn increases yaw.

#include <array>

#include "fvl/geometry/camera.hpp"
#include "fvl/geometry/ego_motion.hpp"
#include "fvl/sim/path.hpp"

namespace fvl::sim {

struct Vec3 {
  double x = 0, y = 0, z = 0;
  Vec3 operator+(Vec3 o) const { return {x + o.x, y + o.y, z + o.z}; }
  Vec3 operator-(Vec3 o) const { return {x - o.x, y - o.y, z - o.z}; }
  Vec3 operator*(double k) const { return {x * k, y * k, z * k}; }
  double dot(Vec3 o) const { return x * o.x + y * o.y + z * o.z; }
};

struct CameraRigSpec {
  int width = 1280, height = 640;
  double horizontal_fov_deg = 65;  ///< 1280 px -> fx = fy = 1004.6 px; vertical FOV 35.4 deg
  /// A real camera's intrinsics (`fvl simulate --camera`, e.g. KITTI's P2: fx = fy = 721.5,
  /// principal point (609.6, 172.9) on 1242 x 375); fx = 0: square pixels, centred principal point
  /// and horizontal_fov_deg.
  double fx = 0, fy = 0, cx = 0, cy = 0;
  double fps = 10;
  double height_m = 1.4;           ///< camera height above the road
  double pitch_deg = 2.0;          ///< down-tilt of the optical axis
  double forward_m = 1.9;          ///< camera ahead of the camera car's rear axle
  double brake_pitch_deg = 0.25;   ///< nose-down pitch per m/s^2 of deceleration
  double vibration_deg = 0.08;     ///< road vibration amplitude (pitch) at 10 m/s
  PinholeCamera intrinsics() const {
    if (fx > 0) return PinholeCamera{fx, fy, cx, cy, width, height};
    return PinholeCamera::from_fov(width, height, horizontal_fov_deg);
  }
};

/// The camera's pose in the ground frame at one instant.
struct CameraPose {
  Vec3 position;                ///< optical centre (X, Y, Z)
  double theta = 0;             ///< heading of the car
  double pitch = 0, roll = 0;   ///< radians; pitch > 0 looks down
  std::array<double, 9> R{};    ///< world -> camera rotation, row-major (rows: camera x, y, z axes)

  static CameraPose make(Vec3 position, double theta, double pitch, double roll);
  /// Camera-frame coordinates of a world point.
  Vec3 to_camera(Vec3 p) const;
  /// World direction of a camera-frame direction.
  Vec3 to_world_dir(Vec3 d) const;
  /// The paper's pose of the camera's ground point (see the header comment).
  Pose2 pose2() const { return {theta, position.x, -position.y}; }
  /// 3x4 camera-to-world matrix [R^T | C] in the ground frame, row-major.
  std::array<double, 12> camera_to_world() const;
};

/// Camera-to-world of `pose` relative to the first camera `first` (KITTI odometry: the world is the
/// camera frame of the first frame, OpenCV axes), 3x4 row-major.
std::array<double, 12> odometry_matrix(const CameraPose& first, const CameraPose& pose);

}  // namespace fvl::sim

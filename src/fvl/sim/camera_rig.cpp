#include "fvl/sim/camera_rig.hpp"

#include <cmath>

namespace fvl::sim {

CameraPose CameraPose::make(Vec3 position, double theta, double pitch, double roll) {
  CameraPose c;
  c.position = position;
  c.theta = theta;
  c.pitch = pitch;
  c.roll = roll;
  const Vec3 f{std::cos(theta), std::sin(theta), 0}, l{-std::sin(theta), std::cos(theta), 0}, u{0, 0, 1};
  // Level camera: x right = -left, y down = -up, z forward; then pitch about x, roll about z.
  const Vec3 x0 = l * -1.0;
  const Vec3 z1 = f * std::cos(pitch) - u * std::sin(pitch);
  const Vec3 y1 = f * -std::sin(pitch) - u * std::cos(pitch);
  const Vec3 x2 = x0 * std::cos(roll) + y1 * std::sin(roll);
  const Vec3 y2 = x0 * -std::sin(roll) + y1 * std::cos(roll);
  c.R = {x2.x, x2.y, x2.z, y2.x, y2.y, y2.z, z1.x, z1.y, z1.z};
  return c;
}

Vec3 CameraPose::to_camera(Vec3 p) const {
  const Vec3 d = p - position;
  return {R[0] * d.x + R[1] * d.y + R[2] * d.z, R[3] * d.x + R[4] * d.y + R[5] * d.z,
          R[6] * d.x + R[7] * d.y + R[8] * d.z};
}

Vec3 CameraPose::to_world_dir(Vec3 d) const {
  return {R[0] * d.x + R[3] * d.y + R[6] * d.z, R[1] * d.x + R[4] * d.y + R[7] * d.z,
          R[2] * d.x + R[5] * d.y + R[8] * d.z};
}

std::array<double, 12> CameraPose::camera_to_world() const {
  return {R[0], R[3], R[6], position.x, R[1], R[4], R[7], position.y, R[2], R[5], R[8], position.z};
}

std::array<double, 12> odometry_matrix(const CameraPose& first, const CameraPose& pose) {
  // M = R1 R^T, t = R1 (C - C1): camera-to-world of `pose` in the frame of `first`.
  const auto& A = first.R;
  const auto& B = pose.R;
  std::array<double, 12> m{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      double s = 0;
      for (int k = 0; k < 3; ++k) s += A[i * 3 + k] * B[j * 3 + k];
      m[i * 4 + j] = s;
    }
  const Vec3 t = first.to_camera(pose.position);
  m[3] = t.x;
  m[7] = t.y;
  m[11] = t.z;
  return m;
}

}  // namespace fvl::sim

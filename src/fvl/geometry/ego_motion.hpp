#pragma once
// Ego-motion of the camera car on the ground plane, in the paper's frame (Method, "Future
// Ego-Motion Cue"): right-handed and fixed to the ego vehicle, heading along +x, y up, so z
// points to the car's right and a positive yaw is a left turn (counter-clockwise seen from above).

#include <vector>

namespace fvl {

/// A 2-D rigid transform of the ground plane: R (a yaw angle, radians) and T = [x, z] (metres).
/// As a pose it places the vehicle frame in a parent frame: p_parent = R p_vehicle + T.
struct Pose2 {
  double yaw = 0, x = 0, z = 0;
};

/// Writes yaw, x, z at `d` as floats, the order of every ego-motion tensor (E, past_ego); returns
/// d + 3.
inline float* put_floats(const Pose2& p, float* d) {
  d[0] = static_cast<float>(p.yaw), d[1] = static_cast<float>(p.x), d[2] = static_cast<float>(p.z);
  return d + 3;
}

/// The rotation R(yaw) acting on [x, z] (x forward, z right): rotates forward towards -z (left)
/// for positive yaw.
struct Rot2 {
  double c = 1, s = 0;  // cos(yaw), sin(yaw)
  static Rot2 of(double yaw);
  double yaw() const;
  /// R v for v = [x, z].
  void apply(double x, double z, double& ox, double& oz) const {
    ox = c * x + s * z;
    oz = -s * x + c * z;
  }
  Rot2 operator*(const Rot2& o) const { return {c * o.c - s * o.s, s * o.c + c * o.s}; }
  Rot2 inverse() const { return {c, -s}; }
};

/// The relative motion from frame t to t+1, R_t^{t+1} and T_t^{t+1}: the pose of the vehicle at
/// t+1 expressed in the vehicle frame at t, from two poses in a common (world) frame.
Pose2 relative_motion(const Pose2& pose_t, const Pose2& pose_t1);

/// The paper's planned ego-motion feature, equations (R_{t0}^{t0+i} = prod_t R_t^{t+1} and
/// T_{t0}^{t0+i} = T_{t0}^{t0+i-1} + R_{t0}^{t0+i-1} T_{t0+i-1}^{t0+i}):
/// given the pairwise motions steps[i-1] = (R, T)_{t0+i-1}^{t0+i} for i = 1..delta, returns
/// E_{t0+i} = [psi^{t0+i}_{t0}, x^{t0+i}_{t0}, z^{t0+i}_{t0}] for i = 1..delta, i.e. the pose at
/// t0+i in the vehicle frame at t0. The yaw is accumulated (not wrapped), so it stays continuous
/// through a full turn.
std::vector<Pose2> compose_planned_ego_motion(const std::vector<Pose2>& steps);

/// Planned ego-motion features E_{t0+1..t0+delta} from world poses: poses[0] is the pose at t0,
/// poses[i] the pose at t0+i. Pairwise motions, then the composition above.
std::vector<Pose2> planned_ego_motion(const std::vector<Pose2>& poses);

/// Yaw difference wrapped to (-pi, pi].
double wrap_angle(double a);

}  // namespace fvl

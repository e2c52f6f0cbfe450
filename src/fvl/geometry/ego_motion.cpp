#include "fvl/geometry/ego_motion.hpp"

#include <cmath>
#include <numbers>

namespace fvl {

Rot2 Rot2::of(double yaw) { return {std::cos(yaw), std::sin(yaw)}; }
double Rot2::yaw() const { return std::atan2(s, c); }

double wrap_angle(double a) {
  a = std::remainder(a, 2 * std::numbers::pi);
  return a <= -std::numbers::pi ? a + 2 * std::numbers::pi : a;
}

Pose2 relative_motion(const Pose2& pose_t, const Pose2& pose_t1) {
  // T_t^{t+1} = R(yaw_t)^T (p_{t+1} - p_t); R_t^{t+1} = R(yaw_t)^T R(yaw_{t+1}).
  Pose2 rel;
  Rot2::of(pose_t.yaw).inverse().apply(pose_t1.x - pose_t.x, pose_t1.z - pose_t.z, rel.x, rel.z);
  rel.yaw = wrap_angle(pose_t1.yaw - pose_t.yaw);
  return rel;
}

std::vector<Pose2> compose_planned_ego_motion(const std::vector<Pose2>& steps) {
  std::vector<Pose2> out;
  out.reserve(steps.size());
  double yaw = 0;  // psi of R_{t0}^{t0+i-1}
  double tx = 0, tz = 0;  // T_{t0}^{t0+i-1}
  for (const Pose2& step : steps) {
    double dx, dz;
    Rot2::of(yaw).apply(step.x, step.z, dx, dz);  // R_{t0}^{t0+i-1} T_{t0+i-1}^{t0+i}
    tx += dx;
    tz += dz;
    yaw += step.yaw;  // R_{t0}^{t0+i} = R_{t0}^{t0+i-1} R_{t0+i-1}^{t0+i}
    out.push_back({yaw, tx, tz});
  }
  return out;
}

std::vector<Pose2> planned_ego_motion(const std::vector<Pose2>& poses) {
  std::vector<Pose2> steps;
  for (std::size_t i = 1; i < poses.size(); ++i) steps.push_back(relative_motion(poses[i - 1], poses[i]));
  return compose_planned_ego_motion(steps);
}

}  // namespace fvl

#pragma once
// Lane-level paths on the ground plane: chains of straight lines and circular arcs, parametrised by
// arc length s (metres). Vehicles' routes and the drawn lane geometry are both paths.
//
// The simulator's ground frame is a plain right-handed map frame: X east, Y north, heading theta
// counter-clockwise from +X, height Z up. It maps to the paper's world frame (x forward, z right,
// yaw positive left) as x = X, z = -Y, yaw = theta (see sim/camera_rig.hpp).

#include <vector>

namespace fvl::sim {

struct Vec2 {
  double x = 0, y = 0;
  Vec2 operator+(Vec2 o) const { return {x + o.x, y + o.y}; }
  Vec2 operator-(Vec2 o) const { return {x - o.x, y - o.y}; }
  Vec2 operator*(double k) const { return {x * k, y * k}; }
  double dot(Vec2 o) const { return x * o.x + y * o.y; }
  double cross(Vec2 o) const { return x * o.y - y * o.x; }
  double norm() const;
  /// Rotated by +90 degrees (the left normal of a direction).
  Vec2 left() const { return {-y, x}; }
  static Vec2 heading(double theta);
};

/// One piece of a path: a line (curvature 0) or an arc of signed curvature (positive = left turn).
struct Segment {
  Vec2 start;
  double theta = 0;      ///< heading at the start
  double length = 0;     ///< metres
  double curvature = 0;  ///< 1/radius, signed; 0 = straight
};

struct PathPoint {
  Vec2 p;
  double theta = 0, curvature = 0;
};

class Path {
 public:
  Path() = default;
  /// Starts a path at `p` heading `theta`.
  Path(Vec2 p, double theta);

  /// Appends a straight piece of `length` metres.
  Path& straight(double length);
  /// Appends an arc of `radius` turning by `angle` radians (positive = left).
  Path& arc(double radius, double angle);
  /// Appends a straight piece to `target` (which must lie ahead along the current heading).
  Path& line_to(Vec2 target);
  /// Appends the turn from the current end (heading h1) into the line through `exit_point` with
  /// heading `exit_theta`: a straight, an arc tangent to both lines of the largest radius that
  /// fits (at most `max_radius`), a straight to `exit_point`.
  Path& fillet_to(Vec2 exit_point, double exit_theta, double max_radius);

  double length() const { return total_; }
  PathPoint at(double s) const;  ///< clamped to [0, length]; beyond the end it extrapolates straight
  Vec2 end() const { return end_; }
  double end_theta() const { return end_theta_; }
  /// The largest |curvature| on [s0, s1].
  double max_curvature(double s0, double s1) const;
  /// Arc length of the point of the path closest to `p`, searched on [s_lo, s_hi].
  double project(Vec2 p, double s_lo, double s_hi) const;
  const std::vector<Segment>& segments() const { return segments_; }

 private:
  void push(const Segment& seg);
  std::vector<Segment> segments_;
  std::vector<double> starts_;  ///< arc length where each segment starts
  Vec2 end_;
  double end_theta_ = 0, total_ = 0;
};

/// theta wrapped to (-pi, pi].
double wrap(double theta);

}  // namespace fvl::sim

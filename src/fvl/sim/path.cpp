#include "fvl/sim/path.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace fvl::sim {

double Vec2::norm() const { return std::hypot(x, y); }
Vec2 Vec2::heading(double theta) { return {std::cos(theta), std::sin(theta)}; }

double wrap(double a) {
  a = std::remainder(a, 2 * std::numbers::pi);
  return a <= -std::numbers::pi ? a + 2 * std::numbers::pi : a;
}

namespace {
PathPoint eval(const Segment& seg, double u) {
  if (seg.curvature == 0) return {seg.start + Vec2::heading(seg.theta) * u, seg.theta, 0};
  const double k = seg.curvature;
  const double th = seg.theta + k * u;
  // Integral of the heading: ((sin th - sin th0) / k, (cos th0 - cos th) / k).
  const Vec2 p{seg.start.x + (std::sin(th) - std::sin(seg.theta)) / k,
               seg.start.y + (std::cos(seg.theta) - std::cos(th)) / k};
  return {p, th, k};
}
}  // namespace

Path::Path(Vec2 p, double theta) : end_(p), end_theta_(theta) {}

void Path::push(const Segment& seg) {
  if (seg.length <= 1e-9) return;
  starts_.push_back(total_);
  segments_.push_back(seg);
  total_ += seg.length;
  const PathPoint e = eval(seg, seg.length);
  end_ = e.p;
  end_theta_ = e.theta;
}

Path& Path::straight(double length) {
  push({end_, end_theta_, length, 0});
  return *this;
}

Path& Path::arc(double radius, double angle) {
  push({end_, end_theta_, radius * std::abs(angle), angle >= 0 ? 1.0 / radius : -1.0 / radius});
  return *this;
}

Path& Path::line_to(Vec2 target) {
  const Vec2 d = target - end_;
  const double along = d.dot(Vec2::heading(end_theta_));
  if (along > 0) push({end_, end_theta_, along, 0});
  return *this;
}

Path& Path::fillet_to(Vec2 q, double exit_theta, double max_radius) {
  const double turn = wrap(exit_theta - end_theta_);
  const Vec2 h1 = Vec2::heading(end_theta_), h2 = Vec2::heading(exit_theta);
  if (std::abs(turn) < 1e-6) {
    // Parallel: straight, or a lane shift by two opposite arcs.
    const Vec2 d = q - end_;
    const double lateral = d.dot(h1.left());
    if (std::abs(lateral) < 1e-3) return line_to(q);
    const double along = d.dot(h1);
    // Two arcs of radius r and angle a: lateral = 2 r (1 - cos a), along = 2 r sin a.
    const double a = 2 * std::atan2(std::abs(lateral), along);
    const double r = along / (2 * std::sin(a));
    const double sgn = lateral > 0 ? 1 : -1;
    arc(r, sgn * a);
    arc(r, -sgn * a);
    return *this;
  }
  // Corner: where the entry line meets the exit line.
  const double denom = h1.cross(h2);
  const double t1 = (q - end_).cross(h2) / denom;  // distance along h1 to the corner
  const Vec2 corner = end_ + h1 * t1;
  const double t2 = (q - corner).dot(h2);          // distance from the corner to q along h2
  const double tan_half = std::tan(std::abs(turn) / 2);
  const double room = std::max(0.0, std::min(t1, t2));
  const double radius = std::max(1.0, std::min(max_radius, room / tan_half));
  const double tangent = radius * tan_half;
  if (t1 - tangent > 0) straight(t1 - tangent);
  arc(radius, turn);
  line_to(q);
  return *this;
}

PathPoint Path::at(double s) const {
  if (segments_.empty()) return {end_, end_theta_, 0};
  if (s <= 0) {
    const Segment& f = segments_.front();
    return {f.start + Vec2::heading(f.theta) * s, f.theta, 0};
  }
  if (s >= total_) return {end_ + Vec2::heading(end_theta_) * (s - total_), end_theta_, 0};
  const auto it = std::upper_bound(starts_.begin(), starts_.end(), s);
  const std::size_t i = static_cast<std::size_t>(it - starts_.begin()) - 1;
  return eval(segments_[i], s - starts_[i]);
}

double Path::max_curvature(double s0, double s1) const {
  double k = 0;
  for (std::size_t i = 0; i < segments_.size(); ++i) {
    const double a = starts_[i], b = a + segments_[i].length;
    if (b >= s0 && a <= s1) k = std::max(k, std::abs(segments_[i].curvature));
  }
  return k;
}

double Path::project(Vec2 q, double s_lo, double s_hi) const {
  s_lo = std::max(0.0, s_lo);
  s_hi = std::min(total_, s_hi);
  if (s_hi <= s_lo) return std::clamp(s_lo, 0.0, total_);
  // Closed form per segment: the foot of the perpendicular on a line, the radial point on an arc.
  double best_s = s_lo, best = 1e300;
  auto consider = [&](double s) {
    s = std::clamp(s, s_lo, s_hi);
    const Vec2 d = at(s).p - q;
    const double e = d.dot(d);
    if (e < best) best = e, best_s = s;
  };
  consider(s_lo);
  consider(s_hi);
  for (std::size_t i = 0; i < segments_.size(); ++i) {
    const Segment& g = segments_[i];
    const double a = starts_[i], b = a + g.length;
    if (b < s_lo || a > s_hi) continue;
    double u;
    if (g.curvature == 0) {
      u = (q - g.start).dot(Vec2::heading(g.theta));
    } else {
      const double k = g.curvature;
      const Vec2 c = g.start + Vec2::heading(g.theta).left() * (1.0 / k);
      const double phi0 = g.theta - (k > 0 ? 1 : -1) * std::numbers::pi / 2;
      const Vec2 r = q - c;
      u = wrap(std::atan2(r.y, r.x) - phi0) / k;
      if (u < 0 || u > g.length) {
        // The far side of the circle: the nearer end of the arc.
        consider(a);
        consider(b);
        continue;
      }
    }
    consider(a + std::clamp(u, 0.0, g.length));
  }
  return best_s;
}

}  // namespace fvl::sim

#include "fvl/sim/traffic.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace fvl::sim {
namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kMaxSteer = 0.6;        // rad, road wheel
constexpr double kSteerRate = 0.7;       // rad/s
constexpr double kMaxJerk = 6.0;         // m/s^3, comfort limit outside emergencies
constexpr double kMaxBrake = -4.5;       // m/s^2, hardest braking a driver uses here
constexpr double kYieldGap = 4.0;       // s, accepted gap before a conflicting vehicle arrives
}  // namespace

const char* label_of(VehicleKind k) {
  switch (k) {
    case VehicleKind::Car: return "Car";
    case VehicleKind::Van: return "Van";
    case VehicleKind::Truck: return "Truck";
  }
  return "Car";
}

int class_code(VehicleKind k) { return static_cast<int>(k) + 1; }

const char* to_string(Role r) {
  switch (r) {
    case Role::Ego: return "ego";
    case Role::Through: return "through";
    case Role::Leading: return "leading";
    case Role::Oncoming: return "oncoming";
    case Role::Crossing: return "crossing";
    case Role::Parked: return "parked";
    case Role::Overtaking: return "overtaking";
  }
  return "?";
}

VehicleBody VehicleBody::random(Rng& rng) {
  static const std::array<std::array<float, 3>, 10> paints{{{0.92f, 0.92f, 0.92f},
                                                           {0.70f, 0.72f, 0.74f},
                                                           {0.08f, 0.08f, 0.09f},
                                                           {0.38f, 0.39f, 0.41f},
                                                           {0.70f, 0.08f, 0.07f},
                                                           {0.10f, 0.22f, 0.55f},
                                                           {0.05f, 0.10f, 0.25f},
                                                           {0.15f, 0.35f, 0.20f},
                                                           {0.75f, 0.68f, 0.52f},
                                                           {0.85f, 0.60f, 0.10f}}};
  VehicleBody b;
  const int kind = rng.choose(std::array<double, 3>{0.80, 0.12, 0.08});
  b.kind = static_cast<VehicleKind>(kind);
  switch (b.kind) {
    case VehicleKind::Car:
      b.length = rng.uniform(4.1, 4.9);
      b.width = rng.uniform(1.72, 1.90);
      b.height = rng.bernoulli(0.3) ? rng.uniform(1.60, 1.78) : rng.uniform(1.38, 1.52);  // SUVs
      b.wheelbase = 0.6 * b.length;
      break;
    case VehicleKind::Van:
      b.length = rng.uniform(4.9, 5.6);
      b.width = rng.uniform(1.92, 2.05);
      b.height = rng.uniform(1.90, 2.35);
      b.wheelbase = 0.6 * b.length;
      break;
    case VehicleKind::Truck:
      b.length = rng.uniform(7.0, 10.0);
      b.width = rng.uniform(2.35, 2.50);
      b.height = rng.uniform(3.0, 3.6);
      b.wheelbase = 0.58 * b.length;
      break;
  }
  b.color = paints[static_cast<std::size_t>(rng.integer(0, static_cast<int>(paints.size()) - 1))];
  for (float& c : b.color) c = static_cast<float>(std::clamp(c + rng.normal(0, 0.03), 0.02, 0.98));
  b.style = rng.integer(0, 1 << 20);
  return b;
}

int Traffic::add(const VehicleBody& body, int route, double s, double v, Role role, Rng& rng) {
  Vehicle a;
  a.id = next_id_++;
  a.body = body;
  a.role = role;
  a.route = route;
  a.s = s;
  const PathPoint p = world_.routes[static_cast<std::size_t>(route)].path.at(s);
  a.x = p.p.x;
  a.y = p.p.y;
  a.theta = p.theta;
  a.v = v;
  const bool truck = body.kind == VehicleKind::Truck;
  a.v_desired = truck ? rng.uniform(8, 11.5) : rng.uniform(9.5, 14.5);
  a.a_max = truck ? rng.uniform(0.9, 1.4) : rng.uniform(1.4, 2.4);
  a.b_comfort = rng.uniform(1.8, 2.8);
  a.headway = rng.uniform(1.0, 1.8);
  a.min_gap = rng.uniform(1.6, 3.0);
  a.lateral_accel = rng.uniform(1.8, 2.8);
  vehicles_.push_back(a);
  return a.id;
}

double Vehicle::offset_at(double s_) const {
  double d = offset0;
  for (const LateralMove& m : moves) {
    const double u = std::clamp((s_ - m.s0) / std::max(m.s1 - m.s0, 1e-6), 0.0, 1.0);
    d += m.delta * u * u * (3 - 2 * u);
  }
  return d;
}

void Traffic::set_lateral(int id, double offset0, std::vector<LateralMove> moves) {
  for (Vehicle& a : vehicles_) {
    if (a.id != id) continue;
    const double before = a.offset_at(a.s);
    a.offset0 = offset0;
    a.moves = std::move(moves);
    const double shift = a.offset_at(a.s) - before;
    const Vec2 p = Vec2{a.x, a.y} + Vec2::heading(a.theta).left() * shift;
    a.x = p.x;
    a.y = p.y;
  }
}

int Traffic::add_parked(const VehicleBody& body, Vec2 center, double theta) {
  Vehicle a;
  a.id = next_id_++;
  a.body = body;
  a.role = Role::Parked;
  a.route = -1;
  const Vec2 rear = center - Vec2::heading(theta) * body.center_offset();
  a.x = rear.x;
  a.y = rear.y;
  a.theta = theta;
  vehicles_.push_back(a);
  return a.id;
}

void Traffic::clear_around(int route, double s_lo, double s_hi, int keep_id) {
  const Route& r = world_.routes[static_cast<std::size_t>(route)];
  std::erase_if(vehicles_, [&](const Vehicle& a) {
    if (a.id == keep_id || a.route < 0) return false;
    const Route& o = world_.routes[static_cast<std::size_t>(a.route)];
    if (o.from_arm != r.from_arm || o.from_lane != r.from_lane) return false;
    return a.s_front() > s_lo && a.s_back() < s_hi;
  });
}

bool Traffic::entry_free(int route, double clearance) const {
  const Route& r = world_.routes[static_cast<std::size_t>(route)];
  for (const Vehicle& a : vehicles_) {
    if (a.route < 0) continue;
    const Route& o = world_.routes[static_cast<std::size_t>(a.route)];
    if (o.from_arm == r.from_arm && o.from_lane == r.from_lane && a.s_back() < clearance) return false;
  }
  return true;
}

const Vehicle* Traffic::find(int id) const {
  for (const Vehicle& a : vehicles_)
    if (a.id == id) return &a;
  return nullptr;
}

std::vector<VehicleSnapshot> Traffic::snapshot() const {
  std::vector<VehicleSnapshot> out;
  out.reserve(vehicles_.size());
  for (const Vehicle& a : vehicles_) {
    VehicleSnapshot s;
    s.id = a.id;
    s.body = a.body;
    s.role = a.role;
    s.center = a.center();
    s.theta = a.theta;
    s.v = a.v;
    s.accel = a.accel;
    s.steer = a.steer;
    s.yaw_rate = a.v * std::tan(a.steer) / a.body.wheelbase;
    out.push_back(s);
  }
  return out;
}

double Traffic::free_speed(const Vehicle& a) const {
  const Path& path = world_.routes[static_cast<std::size_t>(a.route)].path;
  const double here = a.s + a.body.center_offset();
  double limit = a.v_desired, start = 0;
  for (const Segment& g : path.segments()) {
    const double end = start + g.length;
    if (end > here && start < here + 60 && g.curvature != 0) {
      const double vc = std::sqrt(a.lateral_accel / std::abs(g.curvature));
      const double d = std::max(0.0, start - here);
      limit = std::min(limit, std::sqrt(vc * vc + 2 * 0.6 * a.b_comfort * d));
    }
    start = end;
  }
  return std::max(limit, 0.5);
}

double Traffic::idm(const Vehicle& a, double gap, double lead_v) const {
  const double v0 = free_speed(a);
  // Above the desired (or curve) speed, brake in proportion to the excess, at most comfortably:
  // IDM's (v/v0)^4 term would brake hard there.
  const double free = a.v <= v0 ? 1 - std::pow(a.v / v0, 4) : -std::min(1.0, (a.v - v0) / 2.0) * a.b_comfort / a.a_max;
  if (!std::isfinite(gap)) return a.a_max * free;
  const double s_star =
      a.min_gap + std::max(0.0, a.v * a.headway + a.v * (a.v - lead_v) / (2 * std::sqrt(a.a_max * a.b_comfort)));
  const double r = s_star / std::max(gap, 0.1);
  return a.a_max * (free - r * r);
}

void Traffic::leader(const Vehicle& a, double& gap, double& lead_v) const {
  gap = kInf;
  lead_v = 0;
  const Path& path = world_.routes[static_cast<std::size_t>(a.route)].path;
  const Vec2 ca = a.center(), ha = Vec2::heading(a.theta);
  const double sc = a.s + a.body.center_offset();
  for (const Vehicle& b : vehicles_) {
    if (b.id == a.id || b.done) continue;
    const Vec2 cb = b.center();
    const Vec2 d = cb - ca;
    const double along = d.dot(ha);
    if (along <= 0 || along > 70 || std::abs(d.dot(ha.left())) > 25) continue;
    const double sb = path.project(cb, sc + along - 10, sc + along + 10);
    if (sb <= sc) continue;
    const PathPoint pp = path.at(sb);
    // Against the lane a is in (or moving into): its route's path shifted by its lateral offset.
    const double lateral = (cb - (pp.p + Vec2::heading(pp.theta).left() * a.offset_at(sb - a.body.center_offset()))).norm();
    const double rel = std::abs(wrap(b.theta - pp.theta));
    // Extent of b along a's path: its length when aligned, its width when crossing.
    const double extent = 0.5 * (b.body.length * std::abs(std::cos(rel)) + b.body.width * std::abs(std::sin(rel)));
    const double across = 0.5 * (b.body.length * std::abs(std::sin(rel)) + b.body.width * std::abs(std::cos(rel)));
    if (lateral > across + a.body.width / 2) continue;
    // Two vehicles stuck across each other's path (a rare gridlock in the junction): after a few
    // seconds the one with the lower id ignores the other and clears.
    if (rel > std::numbers::pi / 3 && b.v < 0.3 && a.blocked > 3.0 && a.id < b.id) continue;
    // A standing vehicle that only grazes the lane (its centre well off the path) is squeezed past.
    if (b.v < 0.3 && lateral > 1.2 && a.blocked > 4.0) continue;
    const double g = sb - sc - a.body.length / 2 - extent;
    if (g < gap) {
      gap = g;
      lead_v = b.v * std::cos(rel);
    }
  }
}

double Traffic::junction_hold(Vehicle& a, double dt) {
  const Route& r = world_.routes[static_cast<std::size_t>(a.route)];
  const double sf = a.s_front();
  const bool before_line = sf <= r.s_stop + 0.5;
  double hold = kInf;
  if (before_line && world_.control == ControlKind::TrafficLights) {
    const Light light = world_.light(r.from_arm, time_);
    const double dist = r.s_stop - sf;
    if (light == Light::Green) {
      a.yellow_decision = 0;
    } else {
      // The decision to stop or go is taken once, when the light turns yellow; a red light found
      // without a yellow decision always stops the vehicle.
      if (a.yellow_decision == 0) a.yellow_decision = light == Light::Yellow && dist < a.v * a.v / (2 * 3.0) + 1.0 ? +1 : -1;
      const bool committed = a.yellow_decision > 0 && dist < a.v * a.v / (2 * 4.0) + 1.0;
      if (!committed) hold = r.s_stop;
    }
  }
  if (world_.stop_sign(r.from_arm) && !a.released && before_line) {
    if (!a.stopped_at_sign) {
      if (r.s_stop - sf < 3.0 && a.v < 0.3) {
        a.sign_wait += dt;
        if (a.sign_wait >= 1.0) {
          a.stopped_at_sign = true;
          a.stop_done_time = time_;
        }
      }
      hold = std::min(hold, r.s_stop);
    } else {
      // All-way stop: first stopped, first to go.
      bool turn = true;
      if (world_.control == ControlKind::AllWayStop)
        for (const Conflict& c : world_.conflicts[static_cast<std::size_t>(a.route)])
          for (const Vehicle& b : vehicles_)
            if (b.route == c.other && b.stopped_at_sign && !b.released && b.stop_done_time < a.stop_done_time)
              turn = false;
      if (turn) a.released = true;
      else hold = std::min(hold, r.s_stop);
    }
  }
  // Conflicts at the junction: wait while a conflicting vehicle occupies the crossing point, or
  // (when this route must yield) while one with priority would arrive there within the gap.
  double yield_hold = kInf;
  for (const Conflict& c : world_.conflicts[static_cast<std::size_t>(a.route)]) {
    if (sf > c.s_self + 0.5) continue;
    for (const Vehicle& b : vehicles_) {
      if (b.route != c.other || b.done) continue;
      const double bf = b.s_front(), bb = b.s_back();
      bool threat = false;
      if (bf > c.s_other - 2.5 && bb < c.s_other + 2.5) {
        // In the crossing: a threat, unless it is itself stuck waiting and we have the lower id
        // (breaks the rare standoff of two vehicles waiting for each other).
        threat = !(b.v < 0.3 && b.yield_wait > 2.0 && a.id < b.id);
      } else if (bf < c.s_other) {
        const Route& rb = world_.routes[static_cast<std::size_t>(b.route)];
        const bool b_before_line = bf <= rb.s_stop + 0.5;
        const bool b_held = b.held_at >= 0 && b.held_at < c.s_other - 0.5 && b_before_line && b.v < 2.0;
        const double time_to = (c.s_other - bf) / std::max(b.v, 0.5);
        // Waiting makes drivers accept shorter gaps.
        const double accepted = kYieldGap - std::min(1.5, a.yield_wait / 6.0);
        if (c.yield && !b_held && c.s_other - bf < 90 && time_to < accepted) threat = true;
        if (b.released && world_.control == ControlKind::AllWayStop && c.s_other - bf < 12) threat = true;
      }
      if (!threat) continue;
      // Wait at the line; a vehicle already past it waits short of the crossing point.
      const double h = before_line ? r.s_stop : c.s_self - 4.0;
      if (h > sf - 0.3) yield_hold = std::min(yield_hold, h);
    }
  }
  // Waiting time counts until the vehicle is on its way (a short gap in the threats does not reset it).
  if (std::isfinite(yield_hold) && a.v < 0.5) a.yield_wait += dt;
  else if (a.v > 3.0) a.yield_wait = 0;
  // Drivers lose patience: after a long wait they go when the crossing itself is clear. The
  // camera car's planner sooner, so its plan plays out within the video.
  const double patience = a.role == Role::Ego ? 7.0 : 12.0;
  if (a.yield_wait < patience) hold = std::min(hold, yield_hold);
  a.held_at = std::isfinite(hold) ? hold : -1;
  return hold;
}

void Traffic::step(double dt) {
  struct Command {
    double accel, steer;
  };
  std::vector<Command> cmd(vehicles_.size(), {0, 0});
  for (Vehicle& a : vehicles_) {
    auto& c = a.speed_changes;
    while (!c.empty() && c.front().time <= time_) {
      a.v_desired = c.front().v_desired;
      c.erase(c.begin());
    }
  }
  for (std::size_t i = 0; i < vehicles_.size(); ++i) {
    Vehicle& a = vehicles_[i];
    if (a.route < 0 || a.done) continue;
    double gap, lead_v;
    leader(a, gap, lead_v);
    // Reset only once moving again, so a gridlock being broken does not re-form on the next step.
    if (a.v < 0.3 && gap < 3.0) a.blocked += dt;
    else if (a.v > 2.0) a.blocked = 0;
    double acc = idm(a, gap, lead_v);
    const double hold = junction_hold(a, dt);
    bool emergency = std::isfinite(gap) && gap < a.min_gap + a.v * 0.6;
    if (std::isfinite(hold)) {
      Vehicle line = a;
      line.min_gap = 0.4;
      const double line_gap = hold - a.s_front();
      acc = std::min(acc, idm(line, line_gap, 0));
      if (line_gap < a.v * a.v / (2 * 3.0)) emergency = true;
    }
    // Comfort: bounded jerk, except when something is close ahead.
    if (!emergency) acc = std::clamp(acc, a.accel - kMaxJerk * dt, a.accel + kMaxJerk * dt);
    acc = std::clamp(acc, kMaxBrake, a.a_max);
    if (a.v <= 0 && acc < 0) acc = 0;
    // Pure pursuit on the rear axle.
    const Path& path = world_.routes[static_cast<std::size_t>(a.route)].path;
    const double lookahead = std::clamp(2.5 + 0.45 * a.v, 3.5, 10.0);
    const PathPoint tp = path.at(a.s + lookahead);
    const Vec2 target = tp.p + Vec2::heading(tp.theta).left() * a.offset_at(a.s + lookahead);
    const Vec2 d = target - a.rear();
    const double alpha = wrap(std::atan2(d.y, d.x) - a.theta);
    double steer = std::atan2(2 * a.body.wheelbase * std::sin(alpha), lookahead);
    steer = std::clamp(steer, a.steer - kSteerRate * dt, a.steer + kSteerRate * dt);
    cmd[i] = {acc, std::clamp(steer, -kMaxSteer, kMaxSteer)};
  }
  for (std::size_t i = 0; i < vehicles_.size(); ++i) {
    Vehicle& a = vehicles_[i];
    if (a.route < 0 || a.done) continue;
    a.accel = cmd[i].accel;
    a.steer = cmd[i].steer;
    const double v1 = std::max(0.0, a.v + a.accel * dt);
    const double vm = 0.5 * (a.v + v1);
    const double dtheta = vm * std::tan(a.steer) / a.body.wheelbase * dt;
    const double thm = a.theta + dtheta / 2;
    a.x += vm * std::cos(thm) * dt;
    a.y += vm * std::sin(thm) * dt;
    a.theta = wrap(a.theta + dtheta);
    a.v = v1;
    const Path& path = world_.routes[static_cast<std::size_t>(a.route)].path;
    a.s = path.project(a.rear(), a.s - 1.0, a.s + vm * dt + 3.0);
    if (a.s >= path.length() - 0.5) a.done = true;
  }
  std::erase_if(vehicles_, [](const Vehicle& a) { return a.done && a.role != Role::Ego; });
  time_ += dt;
}

}  // namespace fvl::sim

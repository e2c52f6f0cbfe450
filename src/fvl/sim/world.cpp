#include "fvl/sim/world.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "fvl/sim/scene.hpp"

namespace fvl::sim {
namespace {
using std::numbers::pi;
}

const char* to_string(LayoutKind k) {
  switch (k) {
    case LayoutKind::FourWay: return "4-way";
    case LayoutKind::TJunction: return "T-junction";
    case LayoutKind::Arterial: return "arterial";
  }
  return "?";
}
const char* to_string(ControlKind k) {
  switch (k) {
    case ControlKind::TrafficLights: return "traffic-lights";
    case ControlKind::AllWayStop: return "all-way-stop";
    case ControlKind::MinorStop: return "minor-road-stop";
  }
  return "?";
}
const char* to_string(Turn t) {
  switch (t) {
    case Turn::Straight: return "straight";
    case Turn::Left: return "left";
    case Turn::Right: return "right";
  }
  return "?";
}

Light SignalPlan::state(bool major, double t) const {
  const double c = cycle();
  double tau = std::fmod(t - offset, c);
  if (tau < 0) tau += c;
  const double start = major ? 0.0 : green_a + yellow + all_red;
  const double green = major ? green_a : green_b;
  double local = tau - start;
  if (local < 0) local += c;
  if (local < green) return Light::Green;
  if (local < green + yellow) return Light::Yellow;
  return Light::Red;
}

int World::find_route(int from_arm, Turn turn, int from_lane) const {
  for (std::size_t i = 0; i < routes.size(); ++i) {
    const Route& r = routes[i];
    if (r.from_arm == from_arm && r.turn == turn && (from_lane < 0 || r.from_lane == from_lane))
      return static_cast<int>(i);
  }
  return -1;
}

std::vector<int> World::routes_from(int arm, int lane) const {
  std::vector<int> out;
  for (std::size_t i = 0; i < routes.size(); ++i)
    if (routes[i].from_arm == arm && routes[i].from_lane == lane) out.push_back(static_cast<int>(i));
  return out;
}

Light World::light(int arm, double t) const {
  if (control != ControlKind::TrafficLights) return Light::Green;
  return signals.state(arms[static_cast<std::size_t>(arm)].major, t);
}

bool World::stop_sign(int arm) const {
  if (control == ControlKind::AllWayStop) return true;
  if (control == ControlKind::MinorStop) return !arms[static_cast<std::size_t>(arm)].major;
  return false;
}

namespace {

void add_routes(World& w) {
  for (std::size_t a = 0; a < w.arms.size(); ++a) {
    const Arm& in = w.arms[a];
    for (std::size_t b = 0; b < w.arms.size(); ++b) {
      if (a == b) continue;
      const Arm& out = w.arms[b];
      const double delta = wrap(out.theta - (in.theta + pi));
      Turn turn = Turn::Straight;
      if (delta > pi / 4) turn = Turn::Left;
      else if (delta < -pi / 4) turn = Turn::Right;
      for (int i = 0; i < in.lanes_in; ++i) {
        int j;
        if (turn == Turn::Left) {
          if (i != 0) continue;
          j = 0;
        } else if (turn == Turn::Right) {
          if (i != in.lanes_in - 1) continue;
          j = out.lanes_out - 1;
        } else {
          j = std::min(i, out.lanes_out - 1);
        }
        Route r;
        r.from_arm = static_cast<int>(a);
        r.from_lane = i;
        r.to_arm = static_cast<int>(b);
        r.to_lane = j;
        r.turn = turn;
        const double off_in = in.inbound_offset(i), off_out = out.outbound_offset(j);
        Path p(in.point(in.length, off_in), in.theta + pi);
        // Turns start at the stop line and end beyond the far crosswalk, as drivers cut them:
        // radii of ~7 m (right) and ~11 m (left) at a one-lane junction.
        p.line_to(in.point(in.stop_line, off_in));
        r.s_enter = p.length() + (in.stop_line - in.junction);
        p.fillet_to(out.point(out.stop_line, off_out), out.theta, 40.0);
        r.s_exit = p.length() - (out.stop_line - out.junction);
        p.straight(out.length - out.stop_line);
        r.path = std::move(p);
        r.s_stop = in.length - (in.stop_line + 0.6);
        w.routes.push_back(std::move(r));
      }
    }
  }
}

bool same_phase(const World& w, const Route& a, const Route& b) {
  return w.arms[static_cast<std::size_t>(a.from_arm)].major == w.arms[static_cast<std::size_t>(b.from_arm)].major;
}

bool must_yield(const World& w, const Route& self, const Route& other) {
  const bool self_major = w.arms[static_cast<std::size_t>(self.from_arm)].major;
  const bool other_major = w.arms[static_cast<std::size_t>(other.from_arm)].major;
  switch (w.control) {
    case ControlKind::TrafficLights:
      // The lights separate the phases; within a phase a left turn yields (permissive left).
      if (!same_phase(w, self, other)) return false;
      return self.turn == Turn::Left && other.turn != Turn::Left;
    case ControlKind::MinorStop:
      if (!self_major && other_major) return true;
      if (self_major && !other_major) return false;
      return self.turn == Turn::Left && other.turn != Turn::Left;
    case ControlKind::AllWayStop:
      // First come, first served (the arrival order decides, see traffic.cpp); a left turn still
      // yields to an oncoming vehicle released at the same time.
      return self.turn == Turn::Left && other.turn != Turn::Left;
  }
  return false;
}

void add_conflicts(World& w) {
  const std::size_t n = w.routes.size();
  w.conflicts.assign(n, {});
  std::vector<std::vector<std::pair<double, Vec2>>> samples(n);
  for (std::size_t i = 0; i < n; ++i) {
    const Route& r = w.routes[i];
    for (double s = r.s_enter - 1.0; s <= r.s_exit + 4.0; s += 0.5) samples[i].push_back({s, r.path.at(s).p});
  }
  constexpr double kClose = 2.8;
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t j = 0; j < n; ++j) {
      if (i == j) continue;
      const Route &a = w.routes[i], &b = w.routes[j];
      if (a.from_arm == b.from_arm && a.from_lane == b.from_lane) continue;  // one queue, not a conflict
      if (a.from_arm == b.from_arm) continue;  // side by side from the same approach
      bool found = false;
      Conflict c;
      for (const auto& [sa, pa] : samples[i]) {
        double best = kClose * kClose, best_s = 0;
        for (const auto& [sb, pb] : samples[j]) {
          const Vec2 d = pa - pb;
          const double e = d.dot(d);
          if (e < best) best = e, best_s = sb;
        }
        if (best < kClose * kClose) {
          c.other = static_cast<int>(j);
          c.s_self = sa;
          c.s_other = best_s;
          found = true;
          break;
        }
      }
      if (!found) continue;
      c.yield = must_yield(w, a, b);
      w.conflicts[i].push_back(c);
    }
  }
}

std::array<float, 3> facade_color(Rng& rng) {
  static const std::array<std::array<float, 3>, 8> palette{{{0.62f, 0.38f, 0.30f},
                                                            {0.72f, 0.68f, 0.60f},
                                                            {0.55f, 0.55f, 0.57f},
                                                            {0.80f, 0.76f, 0.66f},
                                                            {0.45f, 0.50f, 0.55f},
                                                            {0.66f, 0.52f, 0.40f},
                                                            {0.85f, 0.84f, 0.80f},
                                                            {0.40f, 0.33f, 0.30f}}};
  auto c = palette[static_cast<std::size_t>(rng.integer(0, 7))];
  for (float& v : c) v = static_cast<float>(std::clamp(v + rng.normal(0, 0.04), 0.05, 0.95));
  return c;
}

void add_building(World& w, Vec2 center, double theta, double half_length, double half_width, double height,
                  Rng& rng) {
  StaticBox b;
  b.center = center;
  b.theta = theta;
  b.half_length = half_length;
  b.half_width = half_width;
  b.z0 = 0;
  b.z1 = height;
  b.material = static_cast<int>(Material::Facade);
  b.color = facade_color(rng);
  w.scenery.push_back(b);
}

void add_scenery(World& w, Rng& rng, double height_scale) {
  for (std::size_t a = 0; a < w.arms.size(); ++a) {
    const Arm& arm = w.arms[a];
    for (int side : {+1, -1}) {
      const double half = side > 0 ? arm.half_left() : arm.half_right();
      double along = arm.stop_line + rng.uniform(2.0, 7.0);
      while (along < arm.length - 4) {
        const double len = std::min(rng.uniform(10, 34), arm.length + 6 - along);
        const double setback = half + Arm::kSidewalkWidth + rng.uniform(0.0, 2.5);
        const double depth = rng.uniform(10, 24);
        const double height = height_scale * rng.uniform(5, 26);
        const double mid = along + len / 2;
        add_building(w, arm.point(mid, side * (setback + depth / 2)), arm.theta, len / 2, depth / 2, height, rng);
        along += len + (rng.bernoulli(0.3) ? rng.uniform(3, 12) : 0.4);
      }
    }
    // The backdrop closing the street beyond its far end.
    const double span = std::max(arm.half_left(), arm.half_right()) + 45;
    add_building(w, arm.point(arm.length + 14, 0), arm.theta, 10, span, height_scale * rng.uniform(18, 34), rng);
  }
  // Directions without an arm (the stem side of a T-junction) are built up facing the junction.
  for (double dir : {0.0, pi / 2, pi, 3 * pi / 2}) {
    bool has = false;
    double reach = 0;
    for (const Arm& arm : w.arms) {
      if (std::abs(wrap(arm.theta - dir)) < 0.1) has = true;
      if (std::abs(std::abs(wrap(arm.theta - dir)) - pi / 2) < 0.1)
        reach = std::max(reach, std::max(arm.half_left(), arm.half_right()));
    }
    if (has) continue;
    const double depth = rng.uniform(12, 22);
    const double setback = reach + Arm::kSidewalkWidth + rng.uniform(0.0, 1.5);
    const Vec2 e = Vec2::heading(dir);
    add_building(w, e * (setback + depth / 2), dir + pi / 2, 40, depth / 2, height_scale * rng.uniform(6, 22), rng);
  }
  // Signal heads or stop signs at the right curb of each approach.
  for (std::size_t a = 0; a < w.arms.size(); ++a) {
    const Arm& arm = w.arms[a];
    const Vec2 base = arm.point(arm.stop_line + 0.5, arm.half_left() + 0.9);
    StaticBox pole;
    pole.center = base;
    pole.theta = arm.theta;
    pole.half_length = pole.half_width = 0.1;
    pole.material = static_cast<int>(Material::Metal);
    pole.color = {0.35f, 0.36f, 0.38f};
    if (w.control == ControlKind::TrafficLights) {
      pole.z1 = 4.4;
      w.scenery.push_back(pole);
      StaticBox head = pole;
      head.center = base + arm.dir() * 0.25;
      head.half_length = 0.18;
      head.half_width = 0.18;
      head.z0 = 3.3;
      head.z1 = 4.3;
      head.material = static_cast<int>(Material::Signal);
      head.color = {0.12f, 0.12f, 0.10f};
      head.signal_arm = static_cast<int>(a);
      w.scenery.push_back(head);
    } else if (w.stop_sign(static_cast<int>(a))) {
      pole.z1 = 2.1;
      w.scenery.push_back(pole);
      StaticBox sign = pole;
      sign.center = base + arm.dir() * 0.12;
      sign.half_length = 0.03;
      sign.half_width = 0.38;
      sign.z0 = 1.75;
      sign.z1 = 2.5;
      sign.material = static_cast<int>(Material::Sign);
      sign.color = {0.75f, 0.08f, 0.08f};
      w.scenery.push_back(sign);
    }
  }
  // Parking spots along both curbs of arms with parking lanes.
  for (const Arm& arm : w.arms) {
    if (!arm.parking) continue;
    for (double along = arm.stop_line + 10; along < arm.length - 12; along += 6.6) {
      w.parking_spots.push_back({arm.point(along, arm.lanes_in * arm.lane_width + Arm::kParkingWidth / 2),
                                 arm.theta + pi});
      w.parking_spots.push_back({arm.point(along + 3.3, -(arm.lanes_out * arm.lane_width + Arm::kParkingWidth / 2)),
                                 arm.theta});
    }
  }
}

}  // namespace

World build_world(LayoutKind layout, ControlKind control, Rng& rng, double min_arm_length) {
  World w;
  w.layout = layout;
  w.control = control;
  const double lane_w = rng.uniform(3.2, 3.7);
  auto make_arm = [&](double theta, int lanes, bool major, bool parking) {
    Arm a;
    a.set_theta(theta);
    a.lanes_in = a.lanes_out = lanes;
    a.lane_width = lane_w;
    a.major = major;
    a.parking = parking;
    a.length = std::max(min_arm_length, rng.uniform(200, 240));
    return a;
  };
  switch (layout) {
    case LayoutKind::FourWay: {
      const int major_lanes = rng.bernoulli(0.3) ? 2 : 1;
      const bool park = rng.bernoulli(0.5);
      w.arms.push_back(make_arm(0, major_lanes, true, park));
      w.arms.push_back(make_arm(pi / 2, 1, false, rng.bernoulli(0.5)));
      w.arms.push_back(make_arm(pi, major_lanes, true, park));
      w.arms.push_back(make_arm(3 * pi / 2, 1, false, rng.bernoulli(0.5)));
      break;
    }
    case LayoutKind::TJunction: {
      const int major_lanes = rng.bernoulli(0.25) ? 2 : 1;
      const bool park = rng.bernoulli(0.5);
      w.arms.push_back(make_arm(0, major_lanes, true, park));
      w.arms.push_back(make_arm(pi / 2, 1, false, rng.bernoulli(0.5)));
      w.arms.push_back(make_arm(pi, major_lanes, true, park));
      break;
    }
    case LayoutKind::Arterial: {
      const int major_lanes = rng.bernoulli(0.6) ? 2 : 3;
      w.arms.push_back(make_arm(0, major_lanes, true, false));
      w.arms.push_back(make_arm(pi / 2, 1, false, rng.bernoulli(0.6)));
      w.arms.push_back(make_arm(pi, major_lanes, true, false));
      w.arms.push_back(make_arm(3 * pi / 2, 1, false, rng.bernoulli(0.6)));
      break;
    }
  }
  // Junction box: as deep as the widest crossing street, then a crosswalk, then the stop line.
  for (Arm& a : w.arms) {
    double reach = 0;
    for (const Arm& b : w.arms)
      if (std::abs(std::abs(wrap(b.theta - a.theta)) - pi / 2) < 0.1)
        reach = std::max(reach, std::max(b.half_left(), b.half_right()));
    a.junction = reach + 1.5;
    a.crosswalk_near = a.junction + 0.6;
    a.crosswalk_far = a.junction + 3.6;
    a.stop_line = a.junction + 4.4;
  }
  w.signals.green_a = rng.uniform(16, 30);
  w.signals.green_b = rng.uniform(12, 24);
  w.signals.yellow = 3;
  w.signals.all_red = 1.5;
  w.signals.offset = rng.uniform(0, w.signals.cycle());
  add_routes(w);
  add_conflicts(w);
  add_scenery(w, rng, layout == LayoutKind::Arterial ? 1.3 : 1.0);
  return w;
}

}  // namespace fvl::sim

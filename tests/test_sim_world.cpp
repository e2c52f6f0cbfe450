// The simulated world: lane paths, intersection layouts and routes, signals, the kinematic
// bicycle with its controllers, the camera car's plans, determinism per seed.
#include <cmath>
#include <numbers>

#include <gtest/gtest.h>

#include "fvl/sim/scenario.hpp"
#include "fvl/sim/traffic.hpp"
#include "fvl/sim/world.hpp"

using namespace fvl::sim;

namespace {
using std::numbers::pi;
}

TEST(SimPath, LinesArcsAndFillets) {
  Path p({0, 0}, 0);
  p.straight(10).arc(5, pi / 2).straight(3);
  EXPECT_NEAR(p.length(), 10 + 5 * pi / 2 + 3, 1e-12);
  // The quarter circle of radius 5 to the left ends at (15, 5) heading north.
  const PathPoint mid = p.at(10 + 5 * pi / 2);
  EXPECT_NEAR(mid.p.x, 15, 1e-9);
  EXPECT_NEAR(mid.p.y, 5, 1e-9);
  EXPECT_NEAR(mid.theta, pi / 2, 1e-12);
  EXPECT_NEAR(p.at(10 + 5 * pi / 4).curvature, 0.2, 1e-12);
  EXPECT_NEAR(p.end().y, 8, 1e-9);
  // Projection: closed form on lines and arcs.
  EXPECT_NEAR(p.project({4, 2}, 0, p.length()), 4, 1e-9);
  // Centre (10, 5): a point 4 m from it at -45 degrees projects to the middle of the arc.
  const double s = p.project({10 + 4 * std::cos(pi / 4), 5 - 4 * std::sin(pi / 4)}, 0, p.length());
  EXPECT_NEAR(s, 10 + 5 * pi / 4, 1e-6);
  // A right-angle fillet into the line x = 20 heading south.
  Path q({0, 0}, 0);
  q.fillet_to({20, -15}, -pi / 2, 8);
  EXPECT_NEAR(q.end().x, 20, 1e-9);
  EXPECT_NEAR(q.end().y, -15, 1e-9);
  EXPECT_NEAR(q.end_theta(), -pi / 2, 1e-12);
  EXPECT_NEAR(q.max_curvature(0, q.length()), 1.0 / 8, 1e-12);
}

TEST(SimWorld, LayoutsHaveConsistentRoutes) {
  for (LayoutKind layout : {LayoutKind::FourWay, LayoutKind::TJunction, LayoutKind::Arterial}) {
    Rng rng(7);
    const World w = build_world(layout, ControlKind::TrafficLights, rng);
    ASSERT_EQ(w.arms.size(), layout == LayoutKind::TJunction ? 3u : 4u) << to_string(layout);
    ASSERT_FALSE(w.routes.empty());
    for (const Route& r : w.routes) {
      const Arm& in = w.arms[static_cast<std::size_t>(r.from_arm)];
      const Arm& out = w.arms[static_cast<std::size_t>(r.to_arm)];
      // Starts on its inbound lane heading to the centre, ends on its outbound lane heading out.
      const PathPoint a = r.path.at(0);
      EXPECT_NEAR((a.p - in.point(in.length, in.inbound_offset(r.from_lane))).norm(), 0, 1e-6);
      EXPECT_NEAR(std::abs(wrap(a.theta - (in.theta + pi))), 0, 1e-9);
      EXPECT_NEAR((r.path.end() - out.point(out.length, out.outbound_offset(r.to_lane))).norm(), 0, 1e-6);
      // Heading change matches the turn; the stop line comes before the junction box.
      const double turn = wrap(r.path.end_theta() - a.theta);
      const double expected = r.turn == Turn::Left ? pi / 2 : r.turn == Turn::Right ? -pi / 2 : 0.0;
      EXPECT_NEAR(turn, expected, 1e-6);
      if (r.turn == Turn::Left) {
        EXPECT_EQ(r.from_lane, 0);  // from the lane by the centre line
      }
      EXPECT_LT(r.s_stop, r.s_enter);
      EXPECT_LT(r.s_enter, r.s_exit);
      // Turns are drivable: radius at least 5 m.
      EXPECT_LE(r.path.max_curvature(0, r.path.length()), 1.0 / 5 + 1e-9);
    }
    // A left turn crosses the oncoming straight route and must yield to it (permissive left).
    bool found = false;
    for (std::size_t i = 0; i < w.routes.size(); ++i) {
      if (w.routes[i].turn != Turn::Left) continue;
      for (const Conflict& c : w.conflicts[i]) {
        const Route& o = w.routes[static_cast<std::size_t>(c.other)];
        const double rel = std::abs(wrap(w.arms[static_cast<std::size_t>(o.from_arm)].theta -
                                         w.arms[static_cast<std::size_t>(w.routes[i].from_arm)].theta));
        if (o.turn == Turn::Straight && rel > 3) {
          EXPECT_TRUE(c.yield);
          found = true;
        }
      }
    }
    if (layout != LayoutKind::TJunction) {
      EXPECT_TRUE(found) << to_string(layout);
    }
  }
}

TEST(SimWorld, SignalCycle) {
  SignalPlan s;
  s.green_a = 20;
  s.green_b = 10;
  s.yellow = 3;
  s.all_red = 1;
  s.offset = 5;
  EXPECT_EQ(s.state(true, 5), Light::Green);
  EXPECT_EQ(s.state(true, 24.9), Light::Green);
  EXPECT_EQ(s.state(true, 26), Light::Yellow);
  EXPECT_EQ(s.state(true, 28.5), Light::Red);
  EXPECT_EQ(s.state(false, 28.5), Light::Red);   // all red
  EXPECT_EQ(s.state(false, 29.5), Light::Green); // B starts at 5 + 20 + 3 + 1
  EXPECT_EQ(s.state(false, 40), Light::Yellow);
  EXPECT_EQ(s.state(true, 5 + s.cycle() + 1), Light::Green);
  EXPECT_EQ(s.state(true, 5 - s.cycle() + 1), Light::Green);
}

namespace {
World single_light_world(Light major_state) {
  Rng rng(3);
  World w = build_world(LayoutKind::FourWay, ControlKind::TrafficLights, rng);
  // Phase A green for the first half of a very long cycle, or red throughout the test.
  w.signals.green_a = 500;
  w.signals.green_b = 500;
  w.signals.offset = major_state == Light::Green ? -1 : -510;
  return w;
}
}  // namespace

TEST(SimTraffic, BicycleTracksItsLaneWithinUrbanLimits) {
  const World w = single_light_world(Light::Green);
  for (Turn turn : {Turn::Straight, Turn::Left, Turn::Right}) {
    const int r = w.find_route(0, turn);
    ASSERT_GE(r, 0);
    Traffic traffic(w);
    Rng rng(11);
    VehicleBody body;
    const double start = w.routes[static_cast<std::size_t>(r)].s_stop - 80;
    traffic.add(body, r, start, 8, Role::Through, rng);
    double max_err = 0, max_acc = 0, min_acc = 0, max_yaw_rate = 0;
    const Path& path = w.routes[static_cast<std::size_t>(r)].path;
    for (int k = 0; k < 400 && !traffic.vehicles().empty(); ++k) {
      traffic.step(0.05);
      if (traffic.vehicles().empty()) break;
      const Vehicle& v = traffic.vehicles().front();
      const double s = path.project(v.rear(), v.s - 2, v.s + 2);
      max_err = std::max(max_err, (path.at(s).p - v.rear()).norm());
      max_acc = std::max(max_acc, v.accel);
      min_acc = std::min(min_acc, v.accel);
      max_yaw_rate = std::max(max_yaw_rate, std::abs(v.v * std::tan(v.steer) / v.body.wheelbase));
      EXPECT_LE(v.v, 15.0);
    }
    EXPECT_LT(max_err, turn == Turn::Straight ? 0.05 : 0.8) << to_string(turn);
    EXPECT_LE(max_acc, 2.5);
    EXPECT_GE(min_acc, -3.0) << to_string(turn);  // no emergencies on a free road
    EXPECT_LT(max_yaw_rate, 0.8) << to_string(turn);
    if (turn != Turn::Straight) {
      EXPECT_GT(max_yaw_rate, 0.3) << to_string(turn);
    }
  }
}

TEST(SimTraffic, StopsAtRedLightAndQueues) {
  const World w = single_light_world(Light::Red);
  const int r = w.find_route(0, Turn::Straight);
  Traffic traffic(w);
  Rng rng(5);
  const Route& route = w.routes[static_cast<std::size_t>(r)];
  const int first = traffic.add(VehicleBody{}, r, route.s_stop - 70, 11, Role::Through, rng);
  const int second = traffic.add(VehicleBody{}, r, route.s_stop - 100, 11, Role::Through, rng);
  for (int k = 0; k < 600; ++k) traffic.step(0.05);
  const Vehicle* a = traffic.find(first);
  const Vehicle* b = traffic.find(second);
  ASSERT_TRUE(a && b);
  EXPECT_LT(a->v, 0.05);
  EXPECT_LT(b->v, 0.05);
  EXPECT_LE(a->s_front(), route.s_stop + 0.05);   // at the line, not over it
  EXPECT_GT(a->s_front(), route.s_stop - 2.0);
  const double gap = a->s_back() - b->s_front();  // queued behind, bumper to bumper gap
  EXPECT_GT(gap, 1.0);
  EXPECT_LT(gap, 4.0);
}

TEST(SimScenario, DeterministicPerSeed) {
  ScenarioSpec spec;
  spec.min_seconds = spec.max_seconds = 4;
  const SimulatedVideo a = simulate_video(spec, 42, 3), b = simulate_video(spec, 42, 3);
  const SimulatedVideo c = simulate_video(spec, 43, 3);
  ASSERT_EQ(a.frames.size(), 40u);
  ASSERT_EQ(a.frames.size(), b.frames.size());
  for (std::size_t k = 0; k < a.frames.size(); ++k) {
    ASSERT_EQ(a.frames[k].vehicles.size(), b.frames[k].vehicles.size());
    for (std::size_t i = 0; i < a.frames[k].vehicles.size(); ++i) {
      EXPECT_EQ(a.frames[k].vehicles[i].center.x, b.frames[k].vehicles[i].center.x);
      EXPECT_EQ(a.frames[k].vehicles[i].theta, b.frames[k].vehicles[i].theta);
    }
    EXPECT_EQ(a.frames[k].camera.R, b.frames[k].camera.R);
  }
  bool differs = a.frames.back().vehicles.size() != c.frames.back().vehicles.size();
  if (!differs) differs = a.frames.back().camera.position.x != c.frames.back().camera.position.x;
  EXPECT_TRUE(differs);
}

TEST(SimScenario, TheOddsDecideWhatHappens) {
  // The named odds are the ones the scenario draws with: set to 0 or 1, every video obeys them.
  ScenarioSpec spec;
  spec.min_seconds = spec.max_seconds = 20;  // long enough an approach for a leading vehicle
  spec.odds.straight = 1;
  spec.odds.left = spec.odds.right = 0;
  spec.odds.start_stopped = 0;
  spec.odds.leading = 1;
  spec.odds.conflicting = 0;
  int leads = 0, checked = 0;
  for (int i = 0; i < 12; ++i) {
    const SimulatedVideo v = simulate_video(spec, 5, i);
    // Straight wherever the approach has it (a T-junction's stem has only turns).
    if (v.world.find_route(v.plan.arm, Turn::Straight) >= 0) {
      EXPECT_EQ(v.plan.turn, Turn::Straight) << i;
      ++checked;
    }
    EXPECT_FALSE(v.plan.start_stopped) << i;
    EXPECT_FALSE(v.plan.yield) << i;
    leads += v.plan.lead;  // placed unless the street ahead is too short
  }
  EXPECT_GE(leads, 8);
  EXPECT_GE(checked, 8);
  checked = 0;
  spec.odds = ScenarioOdds{};
  spec.min_seconds = spec.max_seconds = 4;
  spec.odds.straight = spec.odds.right = 0;
  spec.odds.left = 1;
  spec.odds.leading = 0;
  for (int i = 0; i < 12; ++i) {
    const SimulatedVideo v = simulate_video(spec, 5, i);
    if (v.world.find_route(v.plan.arm, Turn::Left) >= 0) {
      EXPECT_EQ(v.plan.turn, Turn::Left) << i;
      ++checked;
    }
    EXPECT_FALSE(v.plan.lead) << i;
  }
  EXPECT_GE(checked, 8);
}

TEST(SimScenario, EgoPlansAreCarriedOut) {
  // Over a handful of videos the camera car's heading change matches its planned turn, and a
  // planned stop makes it stand still for a while.
  ScenarioSpec spec;
  spec.min_seconds = 25;
  spec.max_seconds = 30;
  int turns_checked = 0, turns_planned = 0, stops_checked = 0;
  for (int i = 0; i < 8; ++i) {
    const SimulatedVideo v = simulate_video(spec, 9, i);
    const double yaw = v.yaw_change;
    // A turn may still be under way when the video ends, but never goes the wrong way.
    std::string what = v.plan.describe();
    what.insert(0, std::to_string(i) + ": ");
    if (v.plan.turn == Turn::Left) {
      EXPECT_GT(yaw, -0.05) << what;
      EXPECT_LT(yaw, pi / 2 + 0.3) << what;
    }
    if (v.plan.turn == Turn::Right) {
      EXPECT_LT(yaw, 0.05) << what;
      EXPECT_GT(yaw, -pi / 2 - 0.3) << what;
    }
    if (v.plan.turn == Turn::Straight) {
      EXPECT_NEAR(yaw, 0, 0.1) << what;
    }
    if (v.plan.turn != Turn::Straight) {
      ++turns_planned;
      turns_checked += std::abs(yaw) > 1.3;
    }
    if (v.plan.stop) {
      EXPECT_GT(v.stopped_seconds, 0.5) << i << " " << v.plan.describe();
      ++stops_checked;
    }
    // The camera car never exceeds urban speeds.
    for (const FrameRecord& f : v.frames)
      for (const VehicleSnapshot& s : f.vehicles)
        if (s.id == v.ego_id) {
          EXPECT_LE(s.v, 15.0);
        }
  }
  // Most planned turns are completed within the video.
  EXPECT_GT(turns_planned, 0);
  EXPECT_GE(2 * turns_checked, turns_planned);
  EXPECT_GT(stops_checked, 0);
}

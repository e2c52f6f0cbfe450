#include "fvl/sim/scenario.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace fvl::sim {
namespace {
constexpr double kPi = std::numbers::pi;
constexpr double kDt = 0.05;         // s, simulation step (two per frame at 10 fps)
constexpr double kWarmup = 25;       // s of traffic before the video starts
constexpr double kDeg = kPi / 180;

double duration_of(const ScenarioSpec& spec, Rng& rng) {
  // HEV-I: 10 to 60 s per video; shorter ones are more common.
  const double u = rng.uniform();
  return spec.min_seconds + (spec.max_seconds - spec.min_seconds) * u * (0.5 + 0.5 * u);
}

Role role_of(const World& w, int ego_arm, int route) {
  const int from = w.routes[static_cast<std::size_t>(route)].from_arm;
  if (from == ego_arm) return Role::Through;
  const double rel = std::abs(wrap(w.arms[static_cast<std::size_t>(from)].theta - w.arms[static_cast<std::size_t>(ego_arm)].theta));
  return rel > 3 * kPi / 4 ? Role::Oncoming : Role::Crossing;
}

int pick_route(const World& w, int arm, int lane, Rng& rng) {
  const std::vector<int> options = w.routes_from(arm, lane);
  std::vector<double> weights;
  for (int r : options) {
    const Turn t = w.routes[static_cast<std::size_t>(r)].turn;
    weights.push_back(t == Turn::Straight ? 0.6 : t == Turn::Left ? 0.22 : 0.25);
  }
  return options[static_cast<std::size_t>(rng.choose(weights))];
}

struct LaneFlow {
  int arm, lane;
  double rate;  // vehicles per second
  double next;  // time of the next arrival
};

}  // namespace

std::string EgoPlan::describe() const {
  std::string s = to_string(turn);
  if (stop) s += start_stopped ? ", waiting-then-go" : ", stop-then-go";
  if (yield) s += ", yield";
  return s;
}

int video_frames(const ScenarioSpec& spec, std::uint64_t seed, int index) {
  Rng rng = Rng::stream(seed, static_cast<std::uint64_t>(index), Stream::Scenario);
  return std::max(20, static_cast<int>(std::lround(duration_of(spec, rng) * spec.camera.fps)));
}

SimulatedVideo simulate_video(const ScenarioSpec& spec, std::uint64_t seed, int index) {
  Rng rng = Rng::stream(seed, static_cast<std::uint64_t>(index), Stream::Scenario);
  Rng traffic_rng = Rng::stream(seed, static_cast<std::uint64_t>(index), Stream::Traffic);
  Rng cam_rng = Rng::stream(seed, static_cast<std::uint64_t>(index), Stream::Camera);
  const double fps = spec.camera.fps;
  const int n_frames = std::max(20, static_cast<int>(std::lround(duration_of(spec, rng) * fps)));
  const double T = n_frames / fps;

  // Layout and control.
  const LayoutKind layout = static_cast<LayoutKind>(rng.choose(std::array<double, 3>{0.4, 0.25, 0.35}));
  ControlKind control;
  switch (layout) {
    case LayoutKind::FourWay: control = rng.bernoulli(0.55) ? ControlKind::TrafficLights : ControlKind::AllWayStop; break;
    case LayoutKind::TJunction: control = rng.bernoulli(0.5) ? ControlKind::TrafficLights : ControlKind::MinorStop; break;
    default: control = rng.bernoulli(0.8) ? ControlKind::TrafficLights : ControlKind::MinorStop; break;
  }
  const int n_arms = layout == LayoutKind::TJunction ? 3 : 4;

  // The plan, first in outline (it sets how long the streets must be).
  EgoPlan plan;
  plan.arm = rng.integer(0, n_arms - 1);
  plan.speed = rng.uniform(8.5, 13.0);
  const double turn_pick = rng.uniform();
  const bool lights = control == ControlKind::TrafficLights;
  const double p_stop = 0.45 + 0.4 * std::clamp((T - 20) / 40, 0.0, 1.0);
  const bool light_stop = lights && rng.bernoulli(p_stop);
  const bool start_stopped_pick = rng.bernoulli(0.25);
  const double arrival_frac = rng.uniform(0.12, 0.45);
  const double wait_pick = rng.uniform();
  const double v = plan.speed;

  // Timeline: the arrival at the line, the red wait, then the crossing; the streets are long
  // enough for the approach and for the rest of the video after the junction.
  double arrival = std::clamp(arrival_frac * T, 2.0, 28.0);
  double wait = 0;
  if (light_stop) {
    const double wmax = std::max(4.0, std::min(40.0, T - arrival - 6.0));
    wait = 4.0 + std::max(0.0, wmax - 4.0) * wait_pick;
  }
  const double approach = v * arrival * 0.85;
  const double min_length = std::max(approach + 60, v * std::max(0.0, T - arrival - wait) + 80);

  Rng world_rng = Rng::stream(seed, static_cast<std::uint64_t>(index), Stream::Appearance);
  SimulatedVideo out;
  out.index = index;
  out.world = build_world(layout, control, world_rng, min_length);
  World& world = out.world;
  const Arm& ego_arm = world.arms[static_cast<std::size_t>(plan.arm)];

  // The manoeuvre: among the turns this approach has.
  std::vector<Turn> turns;
  for (Turn t : {Turn::Straight, Turn::Left, Turn::Right})
    if (world.find_route(plan.arm, t) >= 0) turns.push_back(t);
  {
    std::vector<double> w;
    // Mostly turns: the camera car's own turn is what makes its future motion worth knowing (XE).
    for (Turn t : turns) w.push_back(t == Turn::Straight ? 0.22 : t == Turn::Left ? 0.42 : 0.36);
    double total = 0;
    for (double x : w) total += x;
    double u = turn_pick * total;
    plan.turn = turns.back();
    for (std::size_t i = 0; i < turns.size(); ++i) {
      if (u < w[i]) {
        plan.turn = turns[i];
        break;
      }
      u -= w[i];
    }
  }
  std::vector<int> lane_routes;
  for (std::size_t r = 0; r < world.routes.size(); ++r)
    if (world.routes[r].from_arm == plan.arm && world.routes[r].turn == plan.turn) lane_routes.push_back(static_cast<int>(r));
  plan.route = lane_routes[static_cast<std::size_t>(rng.integer(0, static_cast<int>(lane_routes.size()) - 1))];
  const Route& ego_route = world.routes[static_cast<std::size_t>(plan.route)];
  const bool sign = world.stop_sign(plan.arm);
  plan.stop = light_stop || sign;
  plan.start_stopped = plan.stop && start_stopped_pick;
  if (plan.start_stopped) arrival = 0;
  plan.arrival = arrival;
  plan.wait = wait;

  // Signal timing from the plan: red on arrival and green after the wait, or green on arrival.
  if (lights) {
    SignalPlan& sp = world.signals;
    const bool major = ego_arm.major;
    double& own = major ? sp.green_a : sp.green_b;
    double& other = major ? sp.green_b : sp.green_a;
    double green_start;
    if (light_stop) {
      other = std::clamp(std::max(other, wait - 2.0), 10.0, 60.0);
      // The arrival estimate errs late rather than early (queues, braking): 1.5 s of margin.
      green_start = arrival + 1.5 + wait;
    } else {
      own = std::max(own, 16.0);
      green_start = arrival - rng.uniform(2.0, own - 7.0);
    }
    sp.offset = major ? green_start : green_start - (sp.green_a + sp.yellow + sp.all_red);
  }

  // Traffic: arrivals on every inbound lane, the streets pre-filled, parked cars.
  Traffic traffic(world);
  const double density = spec.traffic_density * rng.uniform(0.5, 1.3);
  std::vector<LaneFlow> flows;
  for (std::size_t a = 0; a < world.arms.size(); ++a)
    for (int l = 0; l < world.arms[a].lanes_in; ++l) {
      const double rate = density * (world.arms[a].major ? rng.uniform(0.05, 0.15) : rng.uniform(0.02, 0.08));
      flows.push_back({static_cast<int>(a), l, rate, 0});
    }
  traffic.set_time(-kWarmup);
  for (LaneFlow& f : flows) {
    const Arm& arm = world.arms[static_cast<std::size_t>(f.arm)];
    // Pre-fill the approach (the last ~250 m) and, per route, the street beyond the junction.
    for (double s = std::max(5.0, arm.length - 260) + traffic_rng.exponential(11.0 / f.rate); ;
         s += 9 + traffic_rng.exponential(11.0 / f.rate)) {
      const int r = pick_route(world, f.arm, f.lane, traffic_rng);
      if (s > world.routes[static_cast<std::size_t>(r)].s_stop - 40) break;
      traffic.add(VehicleBody::random(traffic_rng), r, s, traffic_rng.uniform(7, 12), role_of(world, plan.arm, r),
                  traffic_rng);
    }
    for (int r : world.routes_from(f.arm, f.lane)) {
      const Route& route = world.routes[static_cast<std::size_t>(r)];
      const double share = route.turn == Turn::Straight ? 0.55 : 0.22;
      const double end = std::min(route.path.length() - 10, route.s_exit + 260);
      for (double s = route.s_exit + 8 + traffic_rng.exponential(11.0 / (f.rate * share)); s < end;
           s += 10 + traffic_rng.exponential(11.0 / (f.rate * share)))
        traffic.add(VehicleBody::random(traffic_rng), r, s, traffic_rng.uniform(8, 12), role_of(world, plan.arm, r),
                    traffic_rng);
    }
    f.next = -kWarmup + traffic_rng.exponential(1.0 / f.rate);
  }
  for (const World::Spot& spot : world.parking_spots) {
    if (spot.p.norm() > 180 || !traffic_rng.bernoulli(spec.parked_fraction)) continue;
    VehicleBody body = VehicleBody::random(traffic_rng);
    if (body.kind == VehicleKind::Truck) continue;
    traffic.add_parked(body, spot.p, spot.theta);
  }

  // Other drivers change lanes on multi-lane streets: on the approach (from the neighbour lane
  // into their route's, 40-150 m before the line, where the camera sees it) and beyond the
  // junction. Their yaw shows in their flow before their box has moved much (XO).
  auto other_lane_changes = [&](int id, int r, double s0, double v0) {
    const Route& route = world.routes[static_cast<std::size_t>(r)];
    const Arm& from = world.arms[static_cast<std::size_t>(route.from_arm)];
    const Arm& to = world.arms[static_cast<std::size_t>(route.to_arm)];
    double offset0 = 0;
    std::vector<LateralMove> moves;
    const double L_in = std::max(25.0, v0 * traffic_rng.uniform(3.0, 5.0));
    const double at_in = route.s_stop - traffic_rng.uniform(40, 150) - L_in;
    if (from.lanes_in > 1 && route.turn == Turn::Straight && traffic_rng.bernoulli(0.35) && at_in > s0 + 5) {
      const int other = route.from_lane == 0 ? 1 : route.from_lane - 1;
      const int r_other = world.find_route(route.from_arm, Turn::Straight, other);
      if (r_other >= 0 && traffic.entry_free(r_other, s0 + 14)) {
        offset0 = -(other - route.from_lane) * from.lane_width;
        moves.push_back({at_in, at_in + L_in, -offset0});
      }
    }
    const double L_out = std::max(25.0, v0 * traffic_rng.uniform(3.0, 5.0));
    const double at_out = route.s_exit + traffic_rng.uniform(5, 40);
    if (to.lanes_out > 1 && traffic_rng.bernoulli(0.3) && at_out + L_out < route.path.length() - 20) {
      const int other = route.to_lane == 0 ? 1 : route.to_lane - 1;
      moves.push_back({at_out, at_out + L_out, -(other - route.to_lane) * to.lane_width});
    }
    if (offset0 != 0 || !moves.empty()) traffic.set_lateral(id, offset0, std::move(moves));
  };
  auto spawn = [&](double now) {
    for (LaneFlow& f : flows) {
      while (f.next <= now) {
        const Arm& arm = world.arms[static_cast<std::size_t>(f.arm)];
        const int r = pick_route(world, f.arm, f.lane, traffic_rng);
        const double s0 = std::max(0.0, arm.length - 260);
        // Arrivals enter at most ~260 m out (side streets farther out are not modelled).
        if (traffic.entry_free(r, s0 + 14)) {
          const double v0 = traffic_rng.uniform(8, 11);
          const int id = traffic.add(VehicleBody::random(traffic_rng), r, s0, v0, role_of(world, plan.arm, r), traffic_rng);
          other_lane_changes(id, r, s0, v0);
        }
        f.next += traffic_rng.exponential(1.0 / f.rate);
      }
    }
  };
  for (double t = -kWarmup; t < -1e-9; t += kDt) {
    spawn(t);
    traffic.step(kDt);
  }
  traffic.set_time(0);

  // The camera car.
  VehicleBody ego_body;
  ego_body.kind = VehicleKind::Car;
  ego_body.length = 4.6;
  ego_body.width = 1.85;
  ego_body.height = 1.5;
  ego_body.wheelbase = 2.75;
  const double front = ego_body.center_offset() + ego_body.length / 2;
  double ego_s;
  double ego_v;
  if (plan.start_stopped) {
    ego_s = ego_route.s_stop - front - 0.5;
    ego_v = 0;
  } else {
    ego_s = std::max(2.0, ego_route.s_stop - front - v * arrival * 0.85);
    ego_v = v * rng.uniform(0.8, 1.0);
  }
  traffic.clear_around(plan.route, ego_s - 15, ego_s + front + 8 + 2.0 * ego_v, -1);
  // The camera car's lane is clear up to the line: the plan's timing assumes it (a leading
  // vehicle may be placed below).
  traffic.clear_around(plan.route, ego_s, ego_route.s_stop + 1, -1);
  out.ego_id = traffic.add(ego_body, plan.route, ego_s, ego_v, Role::Ego, rng);
  {
    Vehicle& ego = traffic.vehicles().back();
    ego.v_desired = v;
    ego.a_max = rng.uniform(2.0, 2.8);
    ego.b_comfort = rng.uniform(2.4, 3.2);
    ego.headway = 1.4;
    ego.min_gap = 2.5;
    ego.lateral_accel = rng.uniform(2.0, 2.8);
  }

  // The camera car's lane changes: on a multi-lane approach it often starts in the neighbour lane
  // and moves into its manoeuvre's lane; on a multi-lane exit it often moves over. Each is a yaw
  // of ~0.1 rad over a few seconds, begun at a random time.
  double ego_offset0 = 0;
  {
    std::vector<LateralMove> moves;
    const double L_in = std::max(25.0, std::max(ego_v, 6.0) * rng.uniform(3.0, 4.5));
    const double at_in = ego_s + rng.uniform(5, 50);
    if (ego_arm.lanes_in > 1 && !plan.start_stopped && rng.bernoulli(0.75) &&
        at_in + L_in < ego_route.s_stop - front - 20) {
      const int lane = ego_route.from_lane, other = lane == 0 ? 1 : lane - 1;
      const int r_other = world.find_route(plan.arm, Turn::Straight, other);
      if (r_other >= 0) {
        traffic.clear_around(r_other, ego_s - 15, ego_s + front + 8 + 2.0 * ego_v, out.ego_id);
        ego_offset0 = -(other - lane) * ego_arm.lane_width;
        moves.push_back({at_in, at_in + L_in, -ego_offset0});
      }
    }
    const Arm& exit_arm = world.arms[static_cast<std::size_t>(ego_route.to_arm)];
    const double L_out = std::max(25.0, v * rng.uniform(3.0, 4.5));
    const double at_out = ego_route.s_exit + rng.uniform(5, 35);
    if (exit_arm.lanes_out > 1 && rng.bernoulli(0.7) && at_out + L_out < ego_route.path.length() - 20) {
      const int lane = ego_route.to_lane, other = lane == 0 ? 1 : lane - 1;
      moves.push_back({at_out, at_out + L_out, -(other - lane) * exit_arm.lane_width});
    }
    traffic.set_lateral(out.ego_id, ego_offset0, std::move(moves));
  }
  // Slow-downs away from the junction (a pedestrian stepping out, a cyclist, a car pulling out):
  // the desired speed drops for a few seconds, then comes back.
  {
    Vehicle& ego = traffic.vehicles().back();
    const double busy0 = plan.start_stopped ? -1e9 : arrival - 7, busy1 = arrival + wait + 8;
    for (double t = rng.exponential(7.0); t < T; t += rng.uniform(3, 6) + rng.exponential(7.0)) {
      const double dur = rng.uniform(1.5, 3.5), slow = rng.uniform(2.5, 6.0);
      if (t + dur > busy0 && t < busy1) continue;
      ego.speed_changes.push_back({t, slow});
      ego.speed_changes.push_back({t + dur, v});
      t += dur;
    }
  }

  // A leading vehicle in the same lane.
  const double ego_front_s = ego_s + front;
  if (!plan.start_stopped && rng.bernoulli(0.6)) {
    const double gap = rng.uniform(12, 35);
    const double s_lead = ego_front_s + gap;
    // It goes straight where it can, so it does not hold the camera car up behind a turn of its own.
    int r = world.find_route(plan.arm, Turn::Straight, ego_route.from_lane);
    if (r < 0) r = pick_route(world, plan.arm, ego_route.from_lane, traffic_rng);
    if (s_lead + 6 < world.routes[static_cast<std::size_t>(r)].s_stop) {
      traffic.clear_around(plan.route, ego_front_s + 2, s_lead + 14, out.ego_id);
      const VehicleBody body = VehicleBody::random(traffic_rng);
      traffic.add(body, r, s_lead - body.center_offset() + body.length / 2, ego_v * rng.uniform(0.85, 1.05),
                  Role::Leading, traffic_rng);
      // It changes speed now and then (looking for an address, traffic ahead): the camera car
      // brakes and speeds up behind it.
      Vehicle& lead = traffic.vehicles().back();
      for (double t = rng.exponential(5.0); t < T; t += rng.uniform(3, 8))
        lead.speed_changes.push_back({t, rng.bernoulli(0.5) ? rng.uniform(3, 7) : rng.uniform(9, 14)});
      plan.lead = true;
    }
  }
  // A faster vehicle overtaking in the next lane of a multi-lane approach.
  if (ego_arm.lanes_in > 1 && !plan.start_stopped && ego_offset0 == 0 && rng.bernoulli(0.4)) {
    const int lane = ego_route.from_lane == 0 ? 1 : ego_route.from_lane - 1;
    const int r = world.find_route(plan.arm, Turn::Straight, lane);
    if (r >= 0) {
      const double s = ego_s - rng.uniform(8, 20);
      if (s > 2) {
        traffic.clear_around(r, s - 12, s + 12, out.ego_id);
        traffic.add(VehicleBody::random(traffic_rng), r, s, ego_v + 3, Role::Overtaking, traffic_rng);
        traffic.vehicles().back().v_desired = v + 4;
      }
    }
  }
  // Conflicting traffic timed to meet the camera car at the junction: it must yield.
  const bool can_yield_left = plan.turn == Turn::Left && !sign;
  const bool minor_entry = control == ControlKind::MinorStop && !ego_arm.major;
  if ((can_yield_left || minor_entry) && rng.bernoulli(0.65)) {
    const double go_time = plan.start_stopped ? 1.5 : arrival + (light_stop ? wait : 0) + (sign ? 2.0 : 0.0);
    int placed = 0;
    const int wanted = rng.integer(1, 3);
    for (const Conflict& c : world.conflicts[static_cast<std::size_t>(plan.route)]) {
      if (!c.yield || placed >= wanted) continue;
      const Route& other = world.routes[static_cast<std::size_t>(c.other)];
      if (other.turn != Turn::Straight) continue;
      for (int k = placed; k < wanted; ++k) {
        const double vo = rng.uniform(9, 13);
        const double when = go_time + rng.uniform(-0.5, 2.5) + 2.2 * (k - placed);
        const VehicleBody body = VehicleBody::random(traffic_rng);
        const double s = c.s_other - vo * when - body.center_offset() - body.length / 2;
        if (s < 5 || s > other.s_stop - 10) continue;
        traffic.clear_around(c.other, s - 12, s + 12, out.ego_id);
        traffic.add(body, c.other, s, vo, role_of(world, plan.arm, c.other), traffic_rng);
        traffic.vehicles().back().v_desired = vo;
        ++placed;
      }
    }
    plan.yield = placed > 0;
  }
  out.plan = plan;

  // Run: record each frame, then two steps to the next.
  const CameraRigSpec& rig = spec.camera;
  struct Wave {
    double freq, phase, amp;
  };
  std::array<Wave, 3> pitch_waves, roll_waves;
  for (auto* waves : {&pitch_waves, &roll_waves})
    for (Wave& w : *waves) w = {cam_rng.uniform(1.2, 3.8), cam_rng.uniform(0, 2 * kPi), cam_rng.uniform(0.5, 1.0)};
  double dyn_pitch = 0;
  const int steps_per_frame = std::max(1, static_cast<int>(std::lround(1.0 / (fps * kDt))));
  const double dt = 1.0 / (fps * steps_per_frame);
  double prev_theta = 0, unwrapped = 0;
  out.frames.reserve(static_cast<std::size_t>(n_frames));
  for (int k = 0; k < n_frames; ++k) {
    const double t = k / fps;
    const Vehicle* ego = traffic.find(out.ego_id);
    FrameRecord rec;
    rec.time = t;
    rec.vehicles = traffic.snapshot();
    const double vib = rig.vibration_deg * kDeg * (0.25 + ego->v / 10.0);
    double pw = 0, rw = 0;
    for (const Wave& w : pitch_waves) pw += w.amp * std::sin(2 * kPi * w.freq * t + w.phase);
    for (const Wave& w : roll_waves) rw += w.amp * std::sin(2 * kPi * w.freq * t + w.phase);
    const Vec2 cam = ego->rear() + Vec2::heading(ego->theta) * rig.forward_m;
    rec.camera = CameraPose::make({cam.x, cam.y, rig.height_m}, ego->theta,
                                  rig.pitch_deg * kDeg + dyn_pitch + vib * pw / 2, 0.5 * vib * rw / 2);
    if (k == 0) prev_theta = ego->theta;
    unwrapped += wrap(ego->theta - prev_theta);
    prev_theta = ego->theta;
    if (ego->v < 0.2) out.stopped_seconds += 1 / fps;
    out.frames.push_back(std::move(rec));
    for (int s = 0; s < steps_per_frame; ++s) {
      spawn(traffic.time());
      traffic.step(dt);
      // Braking dips the nose (camera looks down), accelerating lifts it: a first-order lag.
      const Vehicle* e = traffic.find(out.ego_id);
      const double target = -rig.brake_pitch_deg * kDeg * e->accel;
      dyn_pitch += (target - dyn_pitch) * std::min(1.0, dt / 0.35);
    }
  }
  out.yaw_change = unwrapped;
  return out;
}

}  // namespace fvl::sim

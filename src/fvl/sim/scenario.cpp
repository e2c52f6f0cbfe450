#include "fvl/sim/scenario.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <optional>

namespace fvl::sim {
namespace {
using std::numbers::pi;
constexpr double kDt = 0.05;         // s, simulation step (two per frame at 10 fps)
constexpr double kWarmup = 25;       // s of traffic before the video starts
constexpr double kDeg = pi / 180;

double duration_of(const ScenarioSpec& spec, Rng& rng) {
  // HEV-I: 10 to 60 s per video; shorter ones are more common.
  const double u = rng.uniform();
  return spec.min_seconds + (spec.max_seconds - spec.min_seconds) * u * (0.5 + 0.5 * u);
}

Role role_of(const World& w, int ego_arm, int route) {
  const int from = w.routes[static_cast<std::size_t>(route)].from_arm;
  if (from == ego_arm) return Role::Through;
  const double rel = std::abs(wrap(w.arms[static_cast<std::size_t>(from)].theta - w.arms[static_cast<std::size_t>(ego_arm)].theta));
  return rel > 3 * pi / 4 ? Role::Oncoming : Role::Crossing;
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

namespace {

struct LaneFlow {
  int arm, lane;
  double rate;  // vehicles per second
  double next;  // time of the next arrival
};

// One video, built in the order its random streams are drawn from (every step draws from the
// streams in a fixed order, so a video depends only on (seed, index, spec)): the junction, the
// camera car's plan, the world, the signals, the traffic, the camera car and the vehicles placed
// for it to meet, then the frames.
class VideoBuilder {
 public:
  VideoBuilder(const ScenarioSpec& spec, std::uint64_t seed, int index)
      : spec_(spec), odds_(spec.odds), seed_(seed), index_(index),
        rng_(Rng::stream(seed, static_cast<std::uint64_t>(index), Stream::Scenario)),
        traffic_rng_(Rng::stream(seed, static_cast<std::uint64_t>(index), Stream::Traffic)),
        cam_rng_(Rng::stream(seed, static_cast<std::uint64_t>(index), Stream::Camera)) {}

  SimulatedVideo run() {
    fps_ = spec_.camera.fps;
    n_frames_ = std::max(20, static_cast<int>(std::lround(duration_of(spec_, rng_) * fps_)));
    T_ = n_frames_ / fps_;
    pick_junction();
    outline_plan();
    Rng world_rng = Rng::stream(seed_, static_cast<std::uint64_t>(index_), Stream::Appearance);
    out_.index = index_;
    out_.world = build_world(layout_, control_, world_rng, min_length_);
    choose_manoeuvre();
    time_signals();
    traffic_.emplace(out_.world);
    fill_traffic();
    for (double t = -kWarmup; t < -1e-9; t += kDt) {
      spawn(t);
      traffic_->step(kDt);
    }
    traffic_->set_time(0);
    place_camera_car();
    camera_car_lane_changes();
    camera_car_slow_downs();
    place_leading_vehicle();
    place_overtaking_vehicle();
    place_conflicting_traffic();
    out_.plan = plan_;
    record_frames();
    return std::move(out_);
  }

 private:
  const World& world() const { return out_.world; }
  const Arm& ego_arm() const { return world().arms[static_cast<std::size_t>(plan_.arm)]; }
  const Route& ego_route() const { return world().routes[static_cast<std::size_t>(plan_.route)]; }

  // Layout and control.
  void pick_junction() {
    layout_ = static_cast<LayoutKind>(rng_.choose(std::array<double, 3>{odds_.four_way, odds_.t_junction, odds_.arterial}));
    switch (layout_) {
      case LayoutKind::FourWay:
        control_ = rng_.bernoulli(odds_.lights_at_four_way) ? ControlKind::TrafficLights : ControlKind::AllWayStop;
        break;
      case LayoutKind::TJunction:
        control_ = rng_.bernoulli(odds_.lights_at_t_junction) ? ControlKind::TrafficLights : ControlKind::MinorStop;
        break;
      default:
        control_ = rng_.bernoulli(odds_.lights_at_arterial) ? ControlKind::TrafficLights : ControlKind::MinorStop;
        break;
    }
  }

  // The plan, first in outline (it sets how long the streets must be).
  void outline_plan() {
    const int n_arms = layout_ == LayoutKind::TJunction ? 3 : 4;
    plan_.arm = rng_.integer(0, n_arms - 1);
    plan_.speed = rng_.uniform(8.5, 13.0);
    turn_pick_ = rng_.uniform();
    lights_ = control_ == ControlKind::TrafficLights;
    const double p_stop = odds_.red_stop + odds_.red_stop_long_extra * std::clamp((T_ - 20) / 40, 0.0, 1.0);
    light_stop_ = lights_ && rng_.bernoulli(p_stop);
    start_stopped_pick_ = rng_.bernoulli(odds_.start_stopped);
    const double arrival_frac = rng_.uniform(0.12, 0.45);
    const double wait_pick = rng_.uniform();
    const double v = plan_.speed;

    // Timeline: the arrival at the line, the red wait, then the crossing; the streets are long
    // enough for the approach and for the rest of the video after the junction.
    arrival_ = std::clamp(arrival_frac * T_, 2.0, 28.0);
    wait_ = 0;
    if (light_stop_) {
      const double wmax = std::max(4.0, std::min(40.0, T_ - arrival_ - 6.0));
      wait_ = 4.0 + std::max(0.0, wmax - 4.0) * wait_pick;
    }
    const double approach = v * arrival_ * 0.85;
    min_length_ = std::max(approach + 60, v * std::max(0.0, T_ - arrival_ - wait_) + 80);
  }

  // The manoeuvre: among the turns this approach has; then the lane's route.
  void choose_manoeuvre() {
    std::vector<Turn> turns;
    for (Turn t : {Turn::Straight, Turn::Left, Turn::Right})
      if (world().find_route(plan_.arm, t) >= 0) turns.push_back(t);
    std::vector<double> w;
    for (Turn t : turns) w.push_back(t == Turn::Straight ? odds_.straight : t == Turn::Left ? odds_.left : odds_.right);
    double total = 0;
    for (double x : w) total += x;
    double u = turn_pick_ * total;
    plan_.turn = turns.back();
    for (std::size_t i = 0; i < turns.size(); ++i) {
      if (u < w[i]) {
        plan_.turn = turns[i];
        break;
      }
      u -= w[i];
    }
    std::vector<int> lane_routes;
    for (std::size_t r = 0; r < world().routes.size(); ++r)
      if (world().routes[r].from_arm == plan_.arm && world().routes[r].turn == plan_.turn)
        lane_routes.push_back(static_cast<int>(r));
    plan_.route = lane_routes[static_cast<std::size_t>(rng_.integer(0, static_cast<int>(lane_routes.size()) - 1))];
    sign_ = world().stop_sign(plan_.arm);
    plan_.stop = light_stop_ || sign_;
    plan_.start_stopped = plan_.stop && start_stopped_pick_;
    if (plan_.start_stopped) arrival_ = 0;
    plan_.arrival = arrival_;
    plan_.wait = wait_;
  }

  // Signal timing from the plan: red on arrival and green after the wait, or green on arrival.
  void time_signals() {
    if (!lights_) return;
    SignalPlan& sp = out_.world.signals;
    const bool major = ego_arm().major;
    double& own = major ? sp.green_a : sp.green_b;
    double& other = major ? sp.green_b : sp.green_a;
    double green_start;
    if (light_stop_) {
      other = std::clamp(std::max(other, wait_ - 2.0), 10.0, 60.0);
      // The arrival estimate errs late rather than early (queues, braking): 1.5 s of margin.
      green_start = arrival_ + 1.5 + wait_;
    } else {
      own = std::max(own, 16.0);
      green_start = arrival_ - rng_.uniform(2.0, own - 7.0);
    }
    sp.offset = major ? green_start : green_start - (sp.green_a + sp.yellow + sp.all_red);
  }

  // Traffic: arrivals on every inbound lane, the streets pre-filled, parked cars.
  void fill_traffic() {
    Traffic& traffic = *traffic_;
    const World& w = world();
    const double density = spec_.traffic_density * rng_.uniform(0.5, 1.3);
    for (std::size_t a = 0; a < w.arms.size(); ++a)
      for (int l = 0; l < w.arms[a].lanes_in; ++l) {
        const double rate = density * (w.arms[a].major ? rng_.uniform(0.05, 0.15) : rng_.uniform(0.02, 0.08));
        flows_.push_back({static_cast<int>(a), l, rate, 0});
      }
    traffic.set_time(-kWarmup);
    for (LaneFlow& f : flows_) {
      const Arm& arm = w.arms[static_cast<std::size_t>(f.arm)];
      // Pre-fill the approach (the last ~250 m) and, per route, the street beyond the junction.
      for (double s = std::max(5.0, arm.length - 260) + traffic_rng_.exponential(11.0 / f.rate); ;
           s += 9 + traffic_rng_.exponential(11.0 / f.rate)) {
        const int r = pick_route(w, f.arm, f.lane, traffic_rng_);
        if (s > w.routes[static_cast<std::size_t>(r)].s_stop - 40) break;
        traffic.add(VehicleBody::random(traffic_rng_), r, s, traffic_rng_.uniform(7, 12), role_of(w, plan_.arm, r),
                    traffic_rng_);
      }
      for (int r : w.routes_from(f.arm, f.lane)) {
        const Route& route = w.routes[static_cast<std::size_t>(r)];
        const double share = route.turn == Turn::Straight ? 0.55 : 0.22;
        const double end = std::min(route.path.length() - 10, route.s_exit + 260);
        for (double s = route.s_exit + 8 + traffic_rng_.exponential(11.0 / (f.rate * share)); s < end;
             s += 10 + traffic_rng_.exponential(11.0 / (f.rate * share)))
          traffic.add(VehicleBody::random(traffic_rng_), r, s, traffic_rng_.uniform(8, 12), role_of(w, plan_.arm, r),
                      traffic_rng_);
      }
      f.next = -kWarmup + traffic_rng_.exponential(1.0 / f.rate);
    }
    for (const World::Spot& spot : w.parking_spots) {
      if (spot.p.norm() > 180 || !traffic_rng_.bernoulli(spec_.parked_fraction)) continue;
      VehicleBody body = VehicleBody::random(traffic_rng_);
      if (body.kind == VehicleKind::Truck) continue;
      traffic.add_parked(body, spot.p, spot.theta);
    }
  }

  // The arrivals due by `now`, each entering at most ~260 m out (side streets farther out are not
  // modelled).
  void spawn(double now) {
    Traffic& traffic = *traffic_;
    for (LaneFlow& f : flows_) {
      while (f.next <= now) {
        const Arm& arm = world().arms[static_cast<std::size_t>(f.arm)];
        const int r = pick_route(world(), f.arm, f.lane, traffic_rng_);
        const double s0 = std::max(0.0, arm.length - 260);
        if (traffic.entry_free(r, s0 + 14)) {
          const double v0 = traffic_rng_.uniform(8, 11);
          const int id = traffic.add(VehicleBody::random(traffic_rng_), r, s0, v0, role_of(world(), plan_.arm, r),
                                     traffic_rng_);
          other_lane_changes(id, r, s0, v0);
        }
        f.next += traffic_rng_.exponential(1.0 / f.rate);
      }
    }
  }

  // Other drivers change lanes on multi-lane streets: on the approach (from the neighbour lane
  // into their route's, 40-150 m before the line, where the camera sees it) and beyond the
  // junction. Their yaw shows in their flow before their box has moved much (XO).
  void other_lane_changes(int id, int r, double s0, double v0) {
    const Route& route = world().routes[static_cast<std::size_t>(r)];
    const Arm& from = world().arms[static_cast<std::size_t>(route.from_arm)];
    const Arm& to = world().arms[static_cast<std::size_t>(route.to_arm)];
    double offset0 = 0;
    std::vector<LateralMove> moves;
    const double L_in = std::max(25.0, v0 * traffic_rng_.uniform(3.0, 5.0));
    const double at_in = route.s_stop - traffic_rng_.uniform(40, 150) - L_in;
    if (from.lanes_in > 1 && route.turn == Turn::Straight && traffic_rng_.bernoulli(odds_.other_lane_change_before) &&
        at_in > s0 + 5) {
      const int other = route.from_lane == 0 ? 1 : route.from_lane - 1;
      const int r_other = world().find_route(route.from_arm, Turn::Straight, other);
      if (r_other >= 0 && traffic_->entry_free(r_other, s0 + 14)) {
        offset0 = -(other - route.from_lane) * from.lane_width;
        moves.push_back({at_in, at_in + L_in, -offset0});
      }
    }
    const double L_out = std::max(25.0, v0 * traffic_rng_.uniform(3.0, 5.0));
    const double at_out = route.s_exit + traffic_rng_.uniform(5, 40);
    if (to.lanes_out > 1 && traffic_rng_.bernoulli(odds_.other_lane_change_after) &&
        at_out + L_out < route.path.length() - 20) {
      const int other = route.to_lane == 0 ? 1 : route.to_lane - 1;
      moves.push_back({at_out, at_out + L_out, -(other - route.to_lane) * to.lane_width});
    }
    if (offset0 != 0 || !moves.empty()) traffic_->set_lateral(id, offset0, std::move(moves));
  }

  // The camera car, at its distance from the line (or waiting at it), its lane cleared.
  void place_camera_car() {
    Traffic& traffic = *traffic_;
    VehicleBody ego_body;
    ego_body.kind = VehicleKind::Car;
    ego_body.length = 4.6;
    ego_body.width = 1.85;
    ego_body.height = 1.5;
    ego_body.wheelbase = 2.75;
    front_ = ego_body.center_offset() + ego_body.length / 2;
    if (plan_.start_stopped) {
      ego_s_ = ego_route().s_stop - front_ - 0.5;
      ego_v_ = 0;
    } else {
      ego_s_ = std::max(2.0, ego_route().s_stop - front_ - plan_.speed * arrival_ * 0.85);
      ego_v_ = plan_.speed * rng_.uniform(0.8, 1.0);
    }
    traffic.clear_around(plan_.route, ego_s_ - 15, ego_s_ + front_ + 8 + 2.0 * ego_v_, -1);
    // The camera car's lane is clear up to the line: the plan's timing assumes it (a leading
    // vehicle may be placed below).
    traffic.clear_around(plan_.route, ego_s_, ego_route().s_stop + 1, -1);
    out_.ego_id = traffic.add(ego_body, plan_.route, ego_s_, ego_v_, Role::Ego, rng_);
    Vehicle& ego = traffic.vehicles().back();
    ego.v_desired = plan_.speed;
    ego.a_max = rng_.uniform(2.0, 2.8);
    ego.b_comfort = rng_.uniform(2.4, 3.2);
    ego.headway = 1.4;
    ego.min_gap = 2.5;
    ego.lateral_accel = rng_.uniform(2.0, 2.8);
  }

  // The camera car's lane changes: on a multi-lane approach it often starts in the neighbour lane
  // and moves into its manoeuvre's lane; on a multi-lane exit it often moves over. Each is a yaw
  // of ~0.1 rad over a few seconds, begun at a random time.
  void camera_car_lane_changes() {
    const Route& route = ego_route();
    std::vector<LateralMove> moves;
    const double L_in = std::max(25.0, std::max(ego_v_, 6.0) * rng_.uniform(3.0, 4.5));
    const double at_in = ego_s_ + rng_.uniform(5, 50);
    if (ego_arm().lanes_in > 1 && !plan_.start_stopped && rng_.bernoulli(odds_.lane_change_before) &&
        at_in + L_in < route.s_stop - front_ - 20) {
      const int lane = route.from_lane, other = lane == 0 ? 1 : lane - 1;
      const int r_other = world().find_route(plan_.arm, Turn::Straight, other);
      if (r_other >= 0) {
        traffic_->clear_around(r_other, ego_s_ - 15, ego_s_ + front_ + 8 + 2.0 * ego_v_, out_.ego_id);
        ego_offset0_ = -(other - lane) * ego_arm().lane_width;
        moves.push_back({at_in, at_in + L_in, -ego_offset0_});
      }
    }
    const Arm& exit_arm = world().arms[static_cast<std::size_t>(route.to_arm)];
    const double L_out = std::max(25.0, plan_.speed * rng_.uniform(3.0, 4.5));
    const double at_out = route.s_exit + rng_.uniform(5, 35);
    if (exit_arm.lanes_out > 1 && rng_.bernoulli(odds_.lane_change_after) && at_out + L_out < route.path.length() - 20) {
      const int lane = route.to_lane, other = lane == 0 ? 1 : lane - 1;
      moves.push_back({at_out, at_out + L_out, -(other - lane) * exit_arm.lane_width});
    }
    traffic_->set_lateral(out_.ego_id, ego_offset0_, std::move(moves));
  }

  // Slow-downs away from the junction (a pedestrian stepping out, a cyclist, a car pulling out):
  // the desired speed drops for a few seconds, then comes back.
  void camera_car_slow_downs() {
    Vehicle& ego = *camera_car();
    const double v = plan_.speed, every = odds_.slow_down_every_s;
    const double busy0 = plan_.start_stopped ? -1e9 : arrival_ - 7, busy1 = arrival_ + wait_ + 8;
    for (double t = rng_.exponential(every); t < T_; t += rng_.uniform(3, 6) + rng_.exponential(every)) {
      const double dur = rng_.uniform(1.5, 3.5), slow = rng_.uniform(2.5, 6.0);
      if (t + dur > busy0 && t < busy1) continue;
      ego.speed_changes.push_back({t, slow});
      ego.speed_changes.push_back({t + dur, v});
      t += dur;
    }
  }

  // A leading vehicle in the same lane.
  void place_leading_vehicle() {
    if (plan_.start_stopped || !rng_.bernoulli(odds_.leading)) return;
    Traffic& traffic = *traffic_;
    const double ego_front_s = ego_s_ + front_;
    const double gap = rng_.uniform(12, 35);
    const double s_lead = ego_front_s + gap;
    // It goes straight where it can, so it does not hold the camera car up behind a turn of its own.
    int r = world().find_route(plan_.arm, Turn::Straight, ego_route().from_lane);
    if (r < 0) r = pick_route(world(), plan_.arm, ego_route().from_lane, traffic_rng_);
    if (s_lead + 6 >= world().routes[static_cast<std::size_t>(r)].s_stop) return;
    traffic.clear_around(plan_.route, ego_front_s + 2, s_lead + 14, out_.ego_id);
    const VehicleBody body = VehicleBody::random(traffic_rng_);
    traffic.add(body, r, s_lead - body.center_offset() + body.length / 2, ego_v_ * rng_.uniform(0.85, 1.05),
                Role::Leading, traffic_rng_);
    // It changes speed now and then (looking for an address, traffic ahead): the camera car
    // brakes and speeds up behind it.
    Vehicle& lead = traffic.vehicles().back();
    for (double t = rng_.exponential(5.0); t < T_; t += rng_.uniform(3, 8))
      lead.speed_changes.push_back({t, rng_.bernoulli(odds_.leading_slow) ? rng_.uniform(3, 7) : rng_.uniform(9, 14)});
    plan_.lead = true;
  }

  // A faster vehicle overtaking in the next lane of a multi-lane approach.
  void place_overtaking_vehicle() {
    if (ego_arm().lanes_in <= 1 || plan_.start_stopped || ego_offset0_ != 0 || !rng_.bernoulli(odds_.overtaking)) return;
    const int lane = ego_route().from_lane == 0 ? 1 : ego_route().from_lane - 1;
    const int r = world().find_route(plan_.arm, Turn::Straight, lane);
    if (r < 0) return;
    const double s = ego_s_ - rng_.uniform(8, 20);
    if (s <= 2) return;
    traffic_->clear_around(r, s - 12, s + 12, out_.ego_id);
    traffic_->add(VehicleBody::random(traffic_rng_), r, s, ego_v_ + 3, Role::Overtaking, traffic_rng_);
    traffic_->vehicles().back().v_desired = plan_.speed + 4;
  }

  // Conflicting traffic timed to meet the camera car at the junction: it must yield.
  void place_conflicting_traffic() {
    const bool can_yield_left = plan_.turn == Turn::Left && !sign_;
    const bool minor_entry = control_ == ControlKind::MinorStop && !ego_arm().major;
    if (!(can_yield_left || minor_entry) || !rng_.bernoulli(odds_.conflicting)) return;
    const double go_time = plan_.start_stopped ? 1.5 : arrival_ + (light_stop_ ? wait_ : 0) + (sign_ ? 2.0 : 0.0);
    int placed = 0;
    const int wanted = rng_.integer(1, 3);
    for (const Conflict& c : world().conflicts[static_cast<std::size_t>(plan_.route)]) {
      if (!c.yield || placed >= wanted) continue;
      const Route& other = world().routes[static_cast<std::size_t>(c.other)];
      if (other.turn != Turn::Straight) continue;
      for (int k = placed; k < wanted; ++k) {
        const double vo = rng_.uniform(9, 13);
        const double when = go_time + rng_.uniform(-0.5, 2.5) + 2.2 * (k - placed);
        const VehicleBody body = VehicleBody::random(traffic_rng_);
        const double s = c.s_other - vo * when - body.center_offset() - body.length / 2;
        if (s < 5 || s > other.s_stop - 10) continue;
        traffic_->clear_around(c.other, s - 12, s + 12, out_.ego_id);
        traffic_->add(body, c.other, s, vo, role_of(world(), plan_.arm, c.other), traffic_rng_);
        traffic_->vehicles().back().v_desired = vo;
        ++placed;
      }
    }
    plan_.yield = placed > 0;
  }

  Vehicle* camera_car() {
    for (Vehicle& v : traffic_->vehicles())
      if (v.id == out_.ego_id) return &v;
    return nullptr;
  }

  // Run: record each frame, then the simulation steps to the next.
  void record_frames() {
    Traffic& traffic = *traffic_;
    const CameraRigSpec& rig = spec_.camera;
    struct Wave {
      double freq, phase, amp;
    };
    std::array<Wave, 3> pitch_waves, roll_waves;
    for (auto* waves : {&pitch_waves, &roll_waves})
      for (Wave& w : *waves) w = {cam_rng_.uniform(1.2, 3.8), cam_rng_.uniform(0, 2 * pi), cam_rng_.uniform(0.5, 1.0)};
    double dyn_pitch = 0;
    const int steps_per_frame = std::max(1, static_cast<int>(std::lround(1.0 / (fps_ * kDt))));
    const double dt = 1.0 / (fps_ * steps_per_frame);
    double prev_theta = 0, unwrapped = 0;
    out_.frames.reserve(static_cast<std::size_t>(n_frames_));
    for (int k = 0; k < n_frames_; ++k) {
      const double t = k / fps_;
      const Vehicle* ego = traffic.find(out_.ego_id);
      FrameRecord rec;
      rec.time = t;
      rec.vehicles = traffic.snapshot();
      const double vib = rig.vibration_deg * kDeg * (0.25 + ego->v / 10.0);
      double pw = 0, rw = 0;
      for (const Wave& w : pitch_waves) pw += w.amp * std::sin(2 * pi * w.freq * t + w.phase);
      for (const Wave& w : roll_waves) rw += w.amp * std::sin(2 * pi * w.freq * t + w.phase);
      const Vec2 cam = ego->rear() + Vec2::heading(ego->theta) * rig.forward_m;
      rec.camera = CameraPose::make({cam.x, cam.y, rig.height_m}, ego->theta,
                                    rig.pitch_deg * kDeg + dyn_pitch + vib * pw / 2, 0.5 * vib * rw / 2);
      if (k == 0) prev_theta = ego->theta;
      unwrapped += wrap(ego->theta - prev_theta);
      prev_theta = ego->theta;
      if (ego->v < 0.2) out_.stopped_seconds += 1 / fps_;
      out_.frames.push_back(std::move(rec));
      for (int s = 0; s < steps_per_frame; ++s) {
        spawn(traffic.time());
        traffic.step(dt);
        // Braking dips the nose (camera looks down), accelerating lifts it: a first-order lag.
        const Vehicle* e = traffic.find(out_.ego_id);
        const double target = -rig.brake_pitch_deg * kDeg * e->accel;
        dyn_pitch += (target - dyn_pitch) * std::min(1.0, dt / 0.35);
      }
    }
    out_.yaw_change = unwrapped;
  }

  const ScenarioSpec& spec_;
  const ScenarioOdds& odds_;
  std::uint64_t seed_;
  int index_;
  Rng rng_, traffic_rng_, cam_rng_;
  double fps_ = 10, T_ = 0;
  int n_frames_ = 0;
  LayoutKind layout_ = LayoutKind::FourWay;
  ControlKind control_ = ControlKind::TrafficLights;
  EgoPlan plan_;
  // Drawn with the outline, used when the world is built.
  double turn_pick_ = 0, arrival_ = 0, wait_ = 0, min_length_ = 0;
  bool lights_ = false, light_stop_ = false, start_stopped_pick_ = false, sign_ = false;
  // The camera car's start.
  double ego_s_ = 0, ego_v_ = 0, front_ = 0, ego_offset0_ = 0;
  SimulatedVideo out_;
  std::optional<Traffic> traffic_;
  std::vector<LaneFlow> flows_;
};

}  // namespace

SimulatedVideo simulate_video(const ScenarioSpec& spec, std::uint64_t seed, int index) {
  return VideoBuilder(spec, seed, index).run();
}

}  // namespace fvl::sim

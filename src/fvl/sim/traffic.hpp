#pragma once
// The moving vehicles: a kinematic bicycle model per vehicle, steered by pure pursuit along its
// route, its speed set by the Intelligent Driver Model (IDM) against the vehicle ahead, stop lines
// (red lights, stop signs) and the vehicles it must yield to at the junction. The camera car is
// one of these vehicles too, so it obeys the same rules.
//
// Kinematic bicycle (reference point: rear axle, wheelbase L, steering angle delta):
//   dX/dt = v cos(theta),  dY/dt = v sin(theta),  dtheta/dt = v tan(delta) / L,  dv/dt = a.
// IDM: a = a_max [1 - (v/v0)^4 - (s*/gap)^2], s* = s0 + v T + v dv / (2 sqrt(a_max b)).

#include <array>
#include <string>
#include <vector>

#include "fvl/sim/world.hpp"

namespace fvl::sim {

enum class VehicleKind { Car, Van, Truck };
/// Store label: "Car", "Van", "Truck".
const char* label_of(VehicleKind k);
/// Class code in gt.txt: 1 Car, 2 Van, 3 Truck (KITTI's order of these types).
int class_code(VehicleKind k);

struct VehicleBody {
  VehicleKind kind = VehicleKind::Car;
  double length = 4.5, width = 1.8, height = 1.5, wheelbase = 2.7;
  std::array<float, 3> color{0.6f, 0.6f, 0.6f};
  int style = 0;  ///< appearance variant (texture offset)
  /// Distance from the rear axle to the body centre: symmetric overhangs.
  double center_offset() const { return wheelbase / 2; }
  static VehicleBody random(Rng& rng);
};

/// What a vehicle does in the scene (for the summary and the statistics).
enum class Role { Ego, Through, Leading, Oncoming, Crossing, Parked, Overtaking };
const char* to_string(Role r);

/// A sideways move relative to the route, driven on a straight part of it: the lateral offset
/// (metres, positive = left of the driving direction) changes by `delta` while the rear axle goes
/// from arc length s0 to s1, along a smoothstep (zero lateral speed at both ends). A lane change
/// is a move of one lane width; a vehicle starting in another lane than its route's carries an
/// initial offset that a move takes back to 0.
struct LateralMove {
  double s0 = 0, s1 = 1, delta = 0;
};

/// A change of a driver's desired speed at a time (a slow-down for something ahead, then back).
struct SpeedChange {
  double time = 0, v_desired = 0;
};

struct Vehicle {
  int id = 0;
  VehicleBody body;
  Role role = Role::Through;
  int route = -1;          ///< index into World::routes; -1 = parked
  double x = 0, y = 0, theta = 0;  ///< rear axle on the ground, heading
  double v = 0, accel = 0, steer = 0;
  double s = 0;            ///< arc length of the rear axle on the route
  // Driver: IDM parameters and limits.
  double v_desired = 11, a_max = 1.8, b_comfort = 2.2, headway = 1.3, min_gap = 2.0, lateral_accel = 2.2;
  // Junction memory.
  bool stopped_at_sign = false, released = false;
  double sign_wait = 0, stop_done_time = 0, yield_wait = 0;
  double blocked = 0;       ///< seconds standing behind something close ahead
  int yellow_decision = 0;  ///< 0 undecided, +1 go, -1 stop
  double held_at = -1;      ///< current hold point (arc length of the front bumper), -1 none
  bool done = false;        ///< reached the end of its route
  double offset0 = 0;       ///< lateral offset from the route at its start (another lane)
  std::vector<LateralMove> moves;  ///< planned sideways moves, by s0
  std::vector<SpeedChange> speed_changes;  ///< by time; applied as the clock passes them

  /// Lateral offset from the route's path at rear-axle arc length s (see LateralMove).
  double offset_at(double s) const;

  Vec2 rear() const { return {x, y}; }
  Vec2 center() const { return rear() + Vec2::heading(theta) * body.center_offset(); }
  double s_front() const { return s + body.center_offset() + body.length / 2; }
  double s_back() const { return s + body.center_offset() - body.length / 2; }
};

/// A vehicle as one frame shows it: enough to draw it and to move its points to the next frame.
struct VehicleSnapshot {
  int id = 0;
  VehicleBody body;
  Role role = Role::Through;
  Vec2 center;   ///< body centre on the ground
  double theta = 0, v = 0, accel = 0, yaw_rate = 0, steer = 0;
};

class Traffic {
 public:
  explicit Traffic(const World& world) : world_(world) {}

  /// Adds a vehicle on `route` with its rear axle at arc length `s`; returns its id.
  int add(const VehicleBody& body, int route, double s, double v, Role role, Rng& rng);
  /// Gives vehicle `id` an initial lateral offset (it starts in another lane than its route's)
  /// and its planned moves; moves it sideways to its offset now.
  void set_lateral(int id, double offset0, std::vector<LateralMove> moves);
  /// Adds a parked vehicle (never moves).
  int add_parked(const VehicleBody& body, Vec2 center, double theta);
  /// Removes vehicles on the same lane as `route` within [s_lo, s_hi] of arc length (to make room).
  void clear_around(int route, double s_lo, double s_hi, int keep_id);

  /// Advances every vehicle by dt seconds; vehicles at the end of their route are removed.
  void step(double dt);

  double time() const { return time_; }
  void set_time(double t) { time_ = t; }
  const std::vector<Vehicle>& vehicles() const { return vehicles_; }
  std::vector<Vehicle>& vehicles() { return vehicles_; }
  const Vehicle* find(int id) const;
  /// Whether the entry of `route` (its first `clearance` metres) is free.
  bool entry_free(int route, double clearance) const;
  std::vector<VehicleSnapshot> snapshot() const;

 private:
  double idm(const Vehicle& a, double gap, double lead_v) const;
  double junction_hold(Vehicle& a, double dt);
  void leader(const Vehicle& a, double& gap, double& lead_v) const;
  double free_speed(const Vehicle& a) const;

  const World& world_;
  std::vector<Vehicle> vehicles_;
  double time_ = 0;
  int next_id_ = 1;
};

}  // namespace fvl::sim

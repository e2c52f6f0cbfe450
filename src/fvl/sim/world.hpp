#pragma once
// The static world of one simulated video: a road intersection (its arms, lanes, stop lines and
// crosswalks), its traffic control (lights or stop signs), the routes vehicles take through it,
// and the scenery beside the roads (buildings, poles, the backdrop closing each street).
//
// Geometry (ground frame of sim/path.hpp, metres): the junction centre is the origin; an arm is a
// straight street leaving the centre along its unit direction e (angle `theta`); its left normal
// is n. Traffic keeps to the right: inbound lanes (driving towards the centre, heading -e) lie at
// lateral offsets +(i + 1/2) w along n, i = 0 the lane next to the centre line; outbound lanes at
// -(j + 1/2) w. Parking lanes, where an arm has them, lie beyond the outer lanes.

#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "fvl/sim/path.hpp"
#include "fvl/sim/rng.hpp"

namespace fvl::sim {

enum class LayoutKind { FourWay, TJunction, Arterial };
enum class ControlKind { TrafficLights, AllWayStop, MinorStop };
const char* to_string(LayoutKind k);
const char* to_string(ControlKind k);

struct Arm {
  double theta = 0;        ///< outward direction
  int lanes_in = 1, lanes_out = 1;
  double lane_width = 3.5;
  bool major = true;       ///< main road: priority under MinorStop; light phase A
  bool parking = false;    ///< a 2.4 m parking lane along each curb
  double length = 220;     ///< from the centre to the far end, metres
  double junction = 8;     ///< distance from the centre where the junction box ends
  double crosswalk_near = 0, crosswalk_far = 0;  ///< crosswalk band, distances from the centre
  double stop_line = 12;   ///< distance from the centre of the stop line's far edge

  static constexpr double kParkingWidth = 2.4;
  static constexpr double kSidewalkWidth = 3.5;
  double cos_theta = 1, sin_theta = 0;  ///< of theta, cached by set_theta (used per pixel)
  void set_theta(double t) {
    theta = t;
    cos_theta = std::cos(t);
    sin_theta = std::sin(t);
  }
  Vec2 dir() const { return {cos_theta, sin_theta}; }
  Vec2 normal() const { return dir().left(); }
  double half_left() const { return lanes_in * lane_width + (parking ? kParkingWidth : 0); }
  double half_right() const { return lanes_out * lane_width + (parking ? kParkingWidth : 0); }
  /// Ground point at distance `along` from the centre and lateral offset `lateral` (along n).
  Vec2 point(double along, double lateral) const { return dir() * along + normal() * lateral; }
  double inbound_offset(int lane) const { return (lane + 0.5) * lane_width; }
  double outbound_offset(int lane) const { return -(lane + 0.5) * lane_width; }
};

enum class Turn { Straight, Left, Right };
const char* to_string(Turn t);

/// A way through the junction: from an inbound lane of one arm to an outbound lane of another.
struct Route {
  int from_arm = 0, from_lane = 0, to_arm = 0, to_lane = 0;
  Turn turn = Turn::Straight;
  Path path;             ///< from the far end of the inbound arm to the far end of the outbound arm
  double s_stop = 0;     ///< arc length of the stop line (where a stopping front bumper halts)
  double s_enter = 0;    ///< arc length where the path enters the junction box
  double s_exit = 0;     ///< ... and leaves it
};

/// Two routes whose junction parts come closer than a vehicle width: who may go first.
struct Conflict {
  int other = 0;         ///< index of the other route
  double s_self = 0;     ///< arc length on this route of the first close approach
  double s_other = 0;    ///< arc length on the other route of the same point
  bool yield = false;    ///< whether this route must yield to the other (by the rules of the road)
};

enum class Light { Green, Yellow, Red };

/// Fixed-time signal plan: phase A (major arms) green, yellow, all red, then phase B, repeating.
struct SignalPlan {
  double green_a = 20, green_b = 15, yellow = 3, all_red = 1.5;
  double offset = 0;  ///< the time (s) at which a phase-A green begins
  double cycle() const { return green_a + green_b + 2 * (yellow + all_red); }
  Light state(bool major, double t) const;
};

/// A static box of the scenery (building, pole, signal head), axis-aligned in its own frame.
struct StaticBox {
  Vec2 center;
  double theta = 0;
  double half_length = 1, half_width = 1;  ///< along theta, across
  double z0 = 0, z1 = 1;
  int material = 0;       ///< sim/render.hpp Material
  std::array<float, 3> color{0.5f, 0.5f, 0.5f};
  int signal_arm = -1;    ///< a signal head facing this arm's approach (its lamp shows the state)
};

struct World {
  LayoutKind layout = LayoutKind::FourWay;
  ControlKind control = ControlKind::TrafficLights;
  std::vector<Arm> arms;
  std::vector<Route> routes;
  std::vector<std::vector<Conflict>> conflicts;  ///< per route
  SignalPlan signals;
  std::vector<StaticBox> scenery;
  /// Parking spots: centre, heading (cars parked along the curb).
  struct Spot {
    Vec2 p;
    double theta;
  };
  std::vector<Spot> parking_spots;

  /// Index of the route from (arm, lane) turning `turn`, or -1.
  int find_route(int from_arm, Turn turn, int from_lane = -1) const;
  /// The routes that start on an inbound lane (for spawning).
  std::vector<int> routes_from(int arm, int lane) const;
  /// Light facing the approach of `arm` at time t (Green everywhere under stop-sign control).
  Light light(int arm, double t) const;
  /// Whether approaches on `arm` must stop at the line before entering (stop sign).
  bool stop_sign(int arm) const;
};

/// Builds a random world of the given layout and control (`rng` draws its dimensions and scenery);
/// every arm is at least `min_arm_length` metres long.
World build_world(LayoutKind layout, ControlKind control, Rng& rng, double min_arm_length = 0);

}  // namespace fvl::sim

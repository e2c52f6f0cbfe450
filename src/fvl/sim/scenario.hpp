#pragma once
// One simulated video: a random intersection, the camera car's plan through it, the other traffic,
// and the world state at every frame. Everything is drawn from the video's own random streams
// (sim/rng.hpp), so a video depends only on (seed, index, settings).
//
// The camera car's plan: a manoeuvre (straight, left or right turn) and whether it stops first
// (red light or stop sign: stop then go) and whether it must yield (a left turn across oncoming
// traffic, or a minor-road entry across the main road). The signal timing is set from the plan so
// that the stop, the wait and the turn fall inside the video, and the turn or the start after a
// stop begins at a random time, often within the 1 s prediction horizon of many windows.

#include <cstdint>
#include <string>
#include <vector>

#include "fvl/sim/camera_rig.hpp"
#include "fvl/sim/traffic.hpp"
#include "fvl/sim/world.hpp"

namespace fvl::sim {

/// The odds of what happens in a video, in one place: the mix of layouts, manoeuvres and events
/// the models learn from. They stand in for real traffic (HEV-I's and KITTI's kinds of scenes);
/// change them for realism only. Probabilities are per video unless said otherwise; weights need
/// not sum to 1. The defaults are the built-in world's (sim/simulator.hpp's kSimulatorVersion):
/// other values give another world for the same seed.
struct ScenarioOdds {
  // The junction.
  double four_way = 0.4, t_junction = 0.25, arterial = 0.35;  ///< layout weights
  double lights_at_four_way = 0.55;   ///< else an all-way stop
  double lights_at_t_junction = 0.5;  ///< else a stop sign on the minor road
  double lights_at_arterial = 0.8;    ///< else a stop sign on the minor road

  // The camera car's plan.
  double straight = 0.22, left = 0.42, right = 0.36;  ///< manoeuvre weights (mostly turns: the camera car's own turn is what makes E worth knowing)
  /// Stopping at a red light it meets: this for a video of 20 s or less, rising by
  /// red_stop_long_extra over 20-60 s (a long video has time for the wait).
  double red_stop = 0.45, red_stop_long_extra = 0.4;
  double start_stopped = 0.25;  ///< of the videos with a stop: already waiting at the line
  double lane_change_before = 0.75;  ///< into the manoeuvre's lane, on a multi-lane approach
  double lane_change_after = 0.7;    ///< over, on a multi-lane exit
  double slow_down_every_s = 7.0;    ///< mean time between slow-downs away from the junction

  // The vehicles placed for the camera car to meet.
  double leading = 0.6;       ///< a vehicle ahead in its lane (not when starting stopped)
  double leading_slow = 0.5;  ///< each of the leading vehicle's speed changes is a slow-down
  double overtaking = 0.4;    ///< a faster vehicle in the next lane of a multi-lane approach
  double conflicting = 0.65;  ///< traffic it must yield to, where it has to (a left turn, a minor-road entry)

  // Other drivers, per vehicle.
  double other_lane_change_before = 0.35;  ///< on a multi-lane approach, going straight
  double other_lane_change_after = 0.3;    ///< on a multi-lane exit
};

struct ScenarioSpec {
  double min_seconds = 10, max_seconds = 60;
  double traffic_density = 1.0;  ///< scales every arrival rate
  double parked_fraction = 0.35; ///< share of parking spots taken
  ScenarioOdds odds;
  CameraRigSpec camera;
};

struct EgoPlan {
  Turn turn = Turn::Straight;
  bool stop = false;           ///< planned to stop at the line before going
  bool start_stopped = false;  ///< already waiting at the line when the video starts
  bool yield = false;          ///< conflicting traffic placed so that it has to yield
  bool lead = false;           ///< a vehicle placed ahead in its lane
  int arm = 0, route = 0;
  double speed = 11;           ///< desired speed, m/s
  double arrival = 0;          ///< expected time at the stop line, s
  double wait = 0;             ///< planned red-light wait, s
  /// "left", "straight, stop-then-go", "left, yield", ...
  std::string describe() const;
};

struct FrameRecord {
  double time = 0;
  CameraPose camera;
  std::vector<VehicleSnapshot> vehicles;  ///< every vehicle, the camera car included
};

struct SimulatedVideo {
  int index = 0;
  World world;
  EgoPlan plan;
  int ego_id = 0;
  std::vector<FrameRecord> frames;  ///< frame k (0-based) is MOT frame k + 1, at time k / fps
  double stopped_seconds = 0;       ///< time the camera car stood still (v < 0.2 m/s)
  double yaw_change = 0;            ///< camera car heading change over the video, radians
};

/// Frames of the video `index` of a set with `seed` (its duration is drawn from the spec).
int video_frames(const ScenarioSpec& spec, std::uint64_t seed, int index);

/// Simulates video `index` of the set with `seed`.
SimulatedVideo simulate_video(const ScenarioSpec& spec, std::uint64_t seed, int index);

}  // namespace fvl::sim

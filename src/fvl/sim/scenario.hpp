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

struct ScenarioSpec {
  double min_seconds = 10, max_seconds = 60;
  double traffic_density = 1.0;  ///< scales every arrival rate
  double parked_fraction = 0.35; ///< share of parking spots taken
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

#pragma once
// A rendered video of a small busy world, for the tests that run the perception pipeline on it.

#include <filesystem>

#include "fvl/sim/simulator.hpp"

namespace fvl::test {

/// `seconds` of a 480 x 240 drive through dense traffic (seed 5) in root/video: frames, noisy
/// detections without ids, odometry, the true poses and the camera.
inline std::filesystem::path render_small_video(const std::filesystem::path& root, int seconds) {
  sim::SimSettings s;
  s.seed = 5;
  s.scenario.min_seconds = s.scenario.max_seconds = seconds;
  s.scenario.camera.width = 480;
  s.scenario.camera.height = 240;
  s.scenario.traffic_density = 2.0;
  s.stats = false;
  const std::filesystem::path dir = root / "video";
  sim::produce_video(s, 1, dir);
  return dir;
}

}  // namespace fvl::test

#pragma once
// Statistics of a dataset like the paper's Fig. 3 (HEV-I statistics), for any TrackSet (simulated,
// KITTI, extracted):
//   (a) track lengths: frames per track;
//   (b) ego yaw: the camera car's yaw change over each prediction horizon, psi of E_{t0+delta}
//       (radians, positive = turning left), at every frame t0 of every video whose pose at t0 and
//       t0 + delta is known (from the tracks' ego poses);
//   (c, d) trajectory lengths: per window (tau past, delta future), the length in pixels of the
//       future path of the box centre, sum_i ||c(Y_{t0+i}) - c(Y_{t0+i-1})|| with Y_{t0} = X_{t0},
//       train and test windows separately.
// Printed as text and drawn as histograms (PNG and SVG) with stats.json beside them.

#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "fvl/data/track.hpp"
#include "fvl/data/window.hpp"

namespace fvl {

struct DatasetStats {
  std::size_t videos = 0, tracks = 0, boxes = 0;
  std::size_t train_windows = 0, test_windows = 0;
  std::vector<double> track_lengths;  ///< frames, one per track
  std::vector<double> ego_yaw;        ///< radians, one per (video, t0) with known poses
  std::vector<double> train_trajectory, test_trajectory;  ///< pixels, one per window
  WindowSpec spec;

  /// Count, mean, median, 90th percentile and max of each distribution, as a few lines of text.
  std::string format_text() const;
  nlohmann::json to_json() const;
  /// Writes track_lengths, ego_yaw, trajectory_train, trajectory_test (.png and .svg) and
  /// stats.json into `dir`.
  void save(const std::filesystem::path& dir) const;
};

DatasetStats compute_dataset_stats(const TrackSet& set, const WindowSpec& spec = {});

}  // namespace fvl

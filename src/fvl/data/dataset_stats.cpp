#include "fvl/data/dataset_stats.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <optional>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "fvl/plot/plot.hpp"
#include "fvl/core/version.hpp"
#include "fvl/geometry/ego_motion.hpp"

namespace fvl {
namespace {

struct Summary {
  std::size_t count = 0;
  double mean = 0, median = 0, p10 = 0, p90 = 0, min = 0, max = 0;
};

Summary summarize(std::vector<double> v) {
  Summary s;
  s.count = v.size();
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  double total = 0;
  for (double x : v) total += x;
  s.mean = total / v.size();
  auto q = [&](double p) { return v[static_cast<std::size_t>(std::lround(p * (v.size() - 1)))]; };
  s.median = q(0.5);
  s.p10 = q(0.1);
  s.p90 = q(0.9);
  s.min = v.front();
  s.max = v.back();
  return s;
}

nlohmann::json summary_json(const Summary& s) {
  return {{"count", s.count}, {"mean", s.mean}, {"median", s.median}, {"p10", s.p10},
          {"p90", s.p90},     {"min", s.min},   {"max", s.max}};
}

std::string line(const std::string& name, const std::string& unit, const Summary& s) {
  return fmt::format("  {:<26} n={:<7} mean {:8.3f}  median {:8.3f}  p10 {:8.3f}  p90 {:8.3f}  max {:8.3f} {}\n",
                     name, s.count, s.mean, s.median, s.p10, s.p90, s.max, unit);
}

}  // namespace

DatasetStats compute_dataset_stats(const TrackSet& set, const WindowSpec& spec) {
  DatasetStats st;
  st.spec = spec;
  st.videos = set.videos.size();
  st.tracks = set.tracks.size();
  // Ego poses per video and frame, gathered from the tracks (every track of a video carries the
  // same camera-car pose at a frame).
  std::map<std::string, std::map<int, Pose2>> poses;
  for (const Track& t : set.tracks) {
    st.boxes += t.size();
    st.track_lengths.push_back(static_cast<double>(t.size()));
    if (!t.has_ego()) continue;
    auto& per_frame = poses[t.video];
    for (std::size_t i = 0; i < t.size(); ++i) per_frame.emplace(t.frames[i], t.ego[i]);
  }
  for (const auto& [video, per_frame] : poses)
    for (const auto& [frame, pose] : per_frame) {
      const auto later = per_frame.find(frame + spec.future);
      if (later == per_frame.end()) continue;
      st.ego_yaw.push_back(relative_motion(pose, later->second).yaw);
    }
  // Future centre path length of every window.
  const std::vector<Window> windows = make_windows(set.tracks, spec);
  for (const Window& w : windows) {
    const Track& t = set.tracks[static_cast<std::size_t>(w.track)];
    double length = 0;
    for (int i = 0; i < spec.future; ++i) {
      const std::size_t a = static_cast<std::size_t>(w.start + spec.past - 1 + i);
      length += center_distance(t.boxes[a], t.boxes[a + 1]);
    }
    const Split split = set.split_of(t);
    if (split == Split::Test) {
      st.test_trajectory.push_back(length);
      ++st.test_windows;
    } else {
      st.train_trajectory.push_back(length);
      ++st.train_windows;
    }
  }
  return st;
}

std::string DatasetStats::format_text() const {
  std::string s = fmt::format("Dataset statistics: {} videos, {} tracks, {} boxes; windows of {}+{} frames: {} train, {} test\n",
                              videos, tracks, boxes, spec.past, spec.future, train_windows, test_windows);
  s += line("track length", "frames", summarize(track_lengths));
  s += line(fmt::format("ego yaw over {} frames", spec.future), "rad (+ left)", summarize(ego_yaw));
  s += line("future trajectory (train)", "px", summarize(train_trajectory));
  s += line("future trajectory (test)", "px", summarize(test_trajectory));
  std::size_t left = 0, right = 0;
  for (double y : ego_yaw) left += y > 0.05, right += y < -0.05;
  s += fmt::format("  ego turning (|yaw| > 0.05 rad per {} frames): {:.1f}% left, {:.1f}% right\n", spec.future,
                   ego_yaw.empty() ? 0.0 : 100.0 * left / ego_yaw.size(),
                   ego_yaw.empty() ? 0.0 : 100.0 * right / ego_yaw.size());
  return s;
}

nlohmann::json DatasetStats::to_json() const {
  return {{"videos", videos},
          {"tracks", tracks},
          {"boxes", boxes},
          {"window", {{"past", spec.past}, {"future", spec.future}, {"stride", spec.stride}}},
          {"train_windows", train_windows},
          {"test_windows", test_windows},
          {"track_length_frames", summary_json(summarize(track_lengths))},
          {"ego_yaw_rad", summary_json(summarize(ego_yaw))},
          {"ego_yaw_definition", "yaw change of the camera car over each window's future (psi of E_{t0+delta}), positive left"},
          {"trajectory_train_px", summary_json(summarize(train_trajectory))},
          {"trajectory_test_px", summary_json(summarize(test_trajectory))},
          {"trajectory_definition", "length of the future path of the box centre from X_{t0} through Y_{t0+delta}"}};
}

void DatasetStats::save(const std::filesystem::path& dir) const {
  std::filesystem::create_directories(dir);
  auto draw = [&](const std::string& file, const std::string& title, const std::string& xlabel,
                  const std::vector<std::pair<std::string, const std::vector<double>*>>& series, int bins,
                  std::optional<std::pair<double, double>> range, bool log_y) {
    plot::Figure fig(title, xlabel, "count");
    for (const auto& [label, values] : series) fig.histogram(label, *values, bins, range);
    fig.log_y(log_y);
    fig.save(dir / (file + ".png"));
    fig.save(dir / (file + ".svg"));
  };
  const double max_len = track_lengths.empty() ? 1 : *std::max_element(track_lengths.begin(), track_lengths.end());
  draw("track_lengths", "(a) Track lengths", "frames per track", {{"tracks", &track_lengths}}, 30,
       std::pair{0.0, std::max(1.0, max_len)}, false);
  draw("ego_yaw", fmt::format("(b) Ego yaw over {} frames", spec.future), "yaw change, rad (positive = left)",
       {{"windows", &ego_yaw}}, 41, std::pair{-1.0, 1.0}, true);
  double max_traj = 1;
  for (const auto* v : {&train_trajectory, &test_trajectory})
    for (double x : *v) max_traj = std::max(max_traj, x);
  const auto traj_range = std::pair{0.0, std::min(max_traj, 600.0)};
  draw("trajectory_train", "(c) Future trajectory lengths, train", "pixels", {{"train", &train_trajectory}}, 30,
       traj_range, true);
  draw("trajectory_test", "(d) Future trajectory lengths, test", "pixels", {{"test", &test_trajectory}}, 30,
       traj_range, true);
  write_result_json(dir / "stats.json", to_json());
}

}  // namespace fvl

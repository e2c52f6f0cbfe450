#include "fvl/data/ego_windows.hpp"

#include <cmath>
#include <map>
#include <set>

#include <fmt/format.h>
#include <torch/torch.h>

#include "fvl/core/error.hpp"

namespace fvl {

std::vector<Pose2> past_ego_motion(const std::vector<Pose2>& poses) {
  std::vector<Pose2> out;
  out.reserve(poses.size());
  for (const Pose2& p : poses) out.push_back(relative_motion(poses.back(), p));
  return out;
}

std::vector<std::pair<std::string, std::vector<std::pair<int, Pose2>>>> video_ego_poses(const TrackSet& set) {
  std::map<std::string, std::map<int, std::pair<Pose2, int>>> by_video;  // frame -> (pose, track id)
  for (const Track& t : set.tracks) {
    if (!t.has_ego()) continue;
    auto& frames = by_video[t.video];
    for (std::size_t i = 0; i < t.frames.size() && i < t.ego.size(); ++i) {
      const auto [it, inserted] = frames.try_emplace(t.frames[i], t.ego[i], t.id);
      if (inserted) continue;
      const Pose2& a = it->second.first;
      const Pose2& b = t.ego[i];
      if (std::abs(wrap_angle(a.yaw - b.yaw)) > 1e-4 || std::abs(a.x - b.x) > 1e-3 || std::abs(a.z - b.z) > 1e-3)
        throw InputError("video " + t.video,
                         fmt::format("tracks {} and {} give different camera poses at frame {}: ({}, {}, {}) and "
                                     "({}, {}, {})",
                                     it->second.second, t.id, t.frames[i], a.yaw, a.x, a.z, b.yaw, b.x, b.z));
    }
  }
  std::vector<std::pair<std::string, std::vector<std::pair<int, Pose2>>>> out;
  for (const auto& [video, frames] : by_video) {
    auto& v = out.emplace_back(video, std::vector<std::pair<int, Pose2>>{}).second;
    for (const auto& [f, pose] : frames) v.emplace_back(f, pose.first);
  }
  return out;
}

EgoWindows make_ego_windows(const TrackSet& set, const WindowSpec& spec) {
  if (spec.past < 1 || spec.future < 1 || spec.stride < 1)
    throw InputError("", "window past, future and stride must be at least 1");
  const int tau = spec.past, delta = spec.future, len = spec.length();
  std::vector<float> past, future;
  EgoWindows w;
  if (!set.videos.empty()) w.fps = set.videos.front().fps;
  for (const auto& [video, poses] : video_ego_poses(set)) {
    std::size_t run_begin = 0;
    for (std::size_t i = 1; i <= poses.size(); ++i) {
      if (i < poses.size() && poses[i].first == poses[i - 1].first + 1) continue;
      for (std::size_t s = run_begin; s + len <= i; s += spec.stride) {
        std::vector<Pose2> p;
        for (int k = 0; k < tau; ++k) p.push_back(poses[s + k].second);
        for (const Pose2& q : past_ego_motion(p)) put_floats(q, &*past.insert(past.end(), 3, 0.f));
        std::vector<Pose2> f;
        for (int k = tau - 1; k < len; ++k) f.push_back(poses[s + k].second);
        for (const Pose2& q : planned_ego_motion(f)) put_floats(q, &*future.insert(future.end(), 3, 0.f));
        w.videos.push_back(video);
        w.frames.push_back(poses[s + tau - 1].first);
      }
      run_begin = i;
    }
  }
  const auto n = static_cast<std::int64_t>(w.videos.size());
  w.past = n ? torch::from_blob(past.data(), {n, tau, 3}, torch::kFloat).clone() : torch::zeros({0, tau, 3});
  w.future = n ? torch::from_blob(future.data(), {n, delta, 3}, torch::kFloat).clone() : torch::zeros({0, delta, 3});
  return w;
}

EgoWindows EgoWindows::of_videos(const std::vector<std::string>& names, bool keep) const {
  const std::set<std::string> in(names.begin(), names.end());
  std::vector<std::int64_t> index;
  EgoWindows out;
  out.fps = fps;
  for (std::size_t i = 0; i < videos.size(); ++i)
    if (in.count(videos[i]) == static_cast<std::size_t>(keep)) {
      index.push_back(static_cast<std::int64_t>(i));
      out.videos.push_back(videos[i]);
      out.frames.push_back(frames[i]);
    }
  const auto idx = torch::tensor(index, torch::kLong);
  out.past = past.index_select(0, idx);
  out.future = future.index_select(0, idx);
  return out;
}

}  // namespace fvl

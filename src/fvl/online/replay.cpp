#include "fvl/online/replay.hpp"

#include <algorithm>
#include <cmath>
#include <map>

#include "fvl/core/error.hpp"

namespace fvl {

std::vector<Pose2> video_poses(const std::vector<Track>& tracks, int first, int last) {
  std::map<int, Pose2> known;
  for (const Track& t : tracks)
    for (std::size_t i = 0; i < t.ego.size() && i < t.frames.size(); ++i) known.emplace(t.frames[i], t.ego[i]);
  if (known.empty() || last < first) return {};
  std::vector<Pose2> out(static_cast<std::size_t>(last - first + 1));
  for (int f = first; f <= last; ++f) {
    auto hi = known.lower_bound(f);
    Pose2 p;
    if (hi != known.end() && hi->first == f) {
      p = hi->second;
    } else if (hi == known.begin()) {
      p = hi->second;
    } else if (hi == known.end()) {
      p = std::prev(hi)->second;
    } else {
      const auto lo = std::prev(hi);
      const double a = double(f - lo->first) / double(hi->first - lo->first);
      const Pose2 &p0 = lo->second, &p1 = hi->second;
      p = {p0.yaw + a * wrap_angle(p1.yaw - p0.yaw), p0.x + a * (p1.x - p0.x), p0.z + a * (p1.z - p0.z)};
    }
    out[f - first] = p;
  }
  return out;
}

std::vector<Pose2> planned_ego_at(const std::vector<Pose2>& poses, int i, int delta) {
  if (i < 0 || i >= static_cast<int>(poses.size())) throw std::out_of_range("planned_ego_at: no pose at that frame");
  std::vector<Pose2> steps;
  const int n = static_cast<int>(poses.size());
  Pose2 last_step{};
  for (int k = 1; k <= delta; ++k) {
    if (i + k < n) {
      last_step = relative_motion(poses[i + k - 1], poses[i + k]);
    } else if (n >= 2 && i + k == n) {
      last_step = relative_motion(poses[n - 2], poses[n - 1]);
    }
    steps.push_back(last_step);
  }
  return compose_planned_ego_motion(steps);
}

std::pair<int, int> frame_range(const std::vector<const Track*>& tracks) {
  int first = 0, last = -1;
  for (const Track* t : tracks) {
    if (t->frames.empty()) continue;
    if (last < first) {
      first = t->frames.front();
      last = t->frames.back();
    }
    first = std::min(first, t->frames.front());
    last = std::max(last, t->frames.back());
  }
  return {first, last};
}

VideoReplay::VideoReplay(std::vector<const Track*> tracks, std::vector<Pose2> poses, int first, int last, int delta)
    : tracks_(std::move(tracks)), cursor_(tracks_.size(), 0), poses_(std::move(poses)), first_(first), last_(last),
      frame_(first), delta_(delta) {
  if (!poses_.empty() && static_cast<int>(poses_.size()) != last - first + 1)
    throw std::invalid_argument("VideoReplay: one pose per frame first..last");
  for (std::size_t k = 0; k < tracks_.size(); ++k)
    while (cursor_[k] < tracks_[k]->frames.size() && tracks_[k]->frames[cursor_[k]] < first) ++cursor_[k];
}

std::optional<OnlineFrame> VideoReplay::next() {
  if (frame_ > last_) return std::nullopt;
  OnlineFrame f;
  f.number = frame_;
  bool all_flow = true;
  std::vector<std::pair<std::size_t, std::size_t>> at;  // (track, index)
  for (std::size_t k = 0; k < tracks_.size(); ++k) {
    const Track& t = *tracks_[k];
    if (cursor_[k] < t.frames.size() && t.frames[cursor_[k]] == frame_) {
      // An interpolated box used a later frame: the track is absent now, and its box comes with
      // the frame that ended the gap.
      if (!t.is_interpolated(cursor_[k])) {
        at.push_back({k, cursor_[k]});
        all_flow = all_flow && t.has_flow();
      }
      ++cursor_[k];
    }
  }
  for (auto [k, i] : at) {
    const Track& t = *tracks_[k];
    TrackedBox b{t.id, t.boxes[i]};
    std::size_t g = i;
    while (g > 0 && t.is_interpolated(g - 1) && t.frames[g - 1] == t.frames[g] - 1) --g;
    b.filled.assign(t.boxes.begin() + g, t.boxes.begin() + i);
    if (all_flow) {
      f.flow.push_back(t.flow[i]);
      f.filled_flow.emplace_back(t.flow.begin() + g, t.flow.begin() + i);
    }
    f.tracks.push_back(std::move(b));
  }
  if (!poses_.empty()) {
    f.ego_pose = poses_[frame_ - first_];
    if (delta_ > 0) f.planned_ego = planned_ego_at(poses_, frame_ - first_, delta_);
  }
  ++frame_;
  return f;
}

int VideoReplay::max_gap() const {
  int longest = 0;
  for (const Track* t : tracks_)
    for (std::size_t i = 0, run = 0; i < t->size(); ++i) {
      run = t->is_interpolated(i) ? run + 1 : 0;
      longest = std::max(longest, static_cast<int>(run));
    }
  return longest;
}

VideoReplay::History VideoReplay::history(int id, int frame, int past, int future) const {
  History h;
  for (const Track* t : tracks_) {
    if (t->id != id) continue;
    const auto it = std::lower_bound(t->frames.begin(), t->frames.end(), frame);
    if (it == t->frames.end() || *it != frame) continue;
    const std::size_t i = static_cast<std::size_t>(it - t->frames.begin());
    std::size_t b = i;
    while (b > 0 && i - b + 1 < static_cast<std::size_t>(past) && t->frames[b - 1] == t->frames[b] - 1) --b;
    h.past.assign(t->boxes.begin() + b, t->boxes.begin() + i + 1);
    for (std::size_t j = i + 1; j < t->size() && j - i <= static_cast<std::size_t>(future); ++j) {
      if (t->frames[j] != t->frames[j - 1] + 1) break;
      h.future.push_back(t->boxes[j]);
    }
    return h;
  }
  return h;
}

}  // namespace fvl

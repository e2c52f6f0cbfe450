#include "fvl/data/track.hpp"

#include <algorithm>
#include <cmath>
#include <random>
#include <set>

#include "fvl/core/error.hpp"

namespace fvl {

bool is_accepted_flow_convention(const std::string& name) {
  return name == kFlowConvention || name == kFlowConventionHevi;
}

const char* to_string(Split s) {
  switch (s) {
    case Split::Train: return "train";
    case Split::Test: return "test";
    case Split::Unassigned: break;
  }
  return "unassigned";
}

Split parse_split(const std::string& s, const std::string& where) {
  if (s == "train") return Split::Train;
  if (s == "test") return Split::Test;
  if (s == "unassigned") return Split::Unassigned;
  throw InputError(where, "unknown split '" + s + "' (expected train, test or unassigned)");
}

void Track::validate(const std::string& where) const {
  const std::string name = where + " (video " + video + ", track " + std::to_string(id) + ")";
  if (frames.empty()) throw InputError(name, "empty track: no frames");
  if (boxes.size() != frames.size())
    throw InputError(name, "has " + std::to_string(frames.size()) + " frame ids but " +
                               std::to_string(boxes.size()) + " boxes");
  if (!flow.empty() && flow.size() != frames.size())
    throw InputError(name, "has " + std::to_string(frames.size()) + " frames but " +
                               std::to_string(flow.size()) + " flow features");
  if (!ego.empty() && ego.size() != frames.size())
    throw InputError(name, "has " + std::to_string(frames.size()) + " frames but " +
                               std::to_string(ego.size()) + " ego poses");
  if (!interpolated.empty() && interpolated.size() != frames.size())
    throw InputError(name, "has " + std::to_string(frames.size()) + " frames but " +
                               std::to_string(interpolated.size()) + " interpolated flags");
  if (width <= 0 || height <= 0) throw InputError(name, "image size is not positive");
  if (!(fps > 0) || !std::isfinite(fps)) throw InputError(name, "frame rate is not positive");
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const std::string at = name + " frame " + std::to_string(frames[i]);
    if (i > 0 && frames[i] <= frames[i - 1])
      throw InputError(at, "frame ids are not strictly increasing (previous " + std::to_string(frames[i - 1]) + ")");
    const Box& b = boxes[i];
    if (!b.finite()) throw InputError(at, "box has a NaN or infinite value");
    if (b.w <= 0 || b.h <= 0) throw InputError(at, "box has non-positive width or height");
    if (!flow.empty())
      for (float v : flow[i])
        if (!std::isfinite(v)) throw InputError(at, "flow feature has a NaN or infinite value");
    if (!ego.empty()) {
      const Pose2& p = ego[i];
      if (!std::isfinite(p.yaw) || !std::isfinite(p.x) || !std::isfinite(p.z))
        throw InputError(at, "ego pose has a NaN or infinite value");
    }
  }
}

const VideoInfo* TrackSet::find_video(const std::string& name) const {
  for (const auto& v : videos)
    if (v.name == name) return &v;
  return nullptr;
}

Split TrackSet::split_of(const Track& t) const {
  const VideoInfo* v = find_video(t.video);
  return v ? v->split : Split::Unassigned;
}

TrackSet TrackSet::subset(Split s) const {
  TrackSet out;
  std::set<std::string> names;
  for (const auto& v : videos)
    if (v.split == s) {
      out.videos.push_back(v);
      names.insert(v.name);
    }
  for (const auto& t : tracks)
    if (names.count(t.video)) out.tracks.push_back(t);
  return out;
}

void TrackSet::validate(const std::string& where) const {
  std::set<std::string> names;
  for (const auto& v : videos) {
    if (!names.insert(v.name).second) throw InputError(where, "video '" + v.name + "' is listed twice");
    if (v.width <= 0 || v.height <= 0) throw InputError(where, "video '" + v.name + "' has no image size");
  }
  std::set<std::pair<std::string, int>> ids;
  for (const auto& t : tracks) {
    if (!names.count(t.video)) throw InputError(where, "track " + std::to_string(t.id) + " names unknown video '" + t.video + "'");
    if (!ids.insert({t.video, t.id}).second)
      throw InputError(where, "video '" + t.video + "' has two tracks with id " + std::to_string(t.id));
    t.validate(where);
  }
}

void split_by_video(TrackSet& set, double train_fraction, unsigned seed) {
  const std::size_t n = set.videos.size();
  if (n == 0) return;
  std::vector<std::size_t> order(n);
  for (std::size_t i = 0; i < n; ++i) order[i] = i;
  // Sort by name first so the split depends on the seed and the video names only, not on the
  // order the videos were read in.
  std::sort(order.begin(), order.end(), [&](auto a, auto b) { return set.videos[a].name < set.videos[b].name; });
  std::mt19937_64 rng(seed);
  std::shuffle(order.begin(), order.end(), rng);
  std::size_t n_train = static_cast<std::size_t>(std::llround(train_fraction * static_cast<double>(n)));
  // Both sides non-empty, unless every video is asked to train (a training set only).
  if (n >= 2 && train_fraction < 1) n_train = std::clamp<std::size_t>(n_train, 1, n - 1);
  for (std::size_t i = 0; i < n; ++i) set.videos[order[i]].split = i < n_train ? Split::Train : Split::Test;
}

}  // namespace fvl

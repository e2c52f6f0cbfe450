#include "fvl/perception/track_builder.hpp"

#include <algorithm>
#include <map>
#include <stdexcept>

#include <fmt/format.h>

namespace fvl::perception {

Box interpolate_box(const Box& p, const Box& q, double s) {
  return {p.cx + s * (q.cx - p.cx), p.cy + s * (q.cy - p.cy), p.w + s * (q.w - p.w), p.h + s * (q.h - p.h)};
}

TrackBuilder::TrackBuilder(TrackBuilderOptions options) : options_(options), sort_(options.sort) {
  if (options_.fill_gaps < 0) throw std::invalid_argument("TrackBuilder: fill_gaps must be >= 0");
  if (options_.retain < 0) throw std::invalid_argument("TrackBuilder: retain must be >= 0");
}

const std::vector<TrackUpdate>& TrackBuilder::update(int frame, const std::vector<Box>& boxes,
                                                     const std::vector<double>& scores) {
  if (started_ && frame != last_frame_ + 1)
    throw std::invalid_argument(fmt::format("TrackBuilder: frame {} after frame {}: frames must be consecutive", frame,
                                            last_frame_));
  started_ = true;
  last_frame_ = frame;
  const std::vector<TrackedObject> reported = sort_.update(boxes, scores);
  updates_.clear();
  std::size_t k = 0;
  for (const TrackedObject& m : sort_.matched()) {
    // matched() and the output are both sorted by id, the output a subset.
    const bool is_reported = k < reported.size() && reported[k].id == m.id;
    if (is_reported) ++k;
    if (!is_reported && !options_.backfill) continue;
    Built& t = tracks_[m.id];
    t.confirmed = t.confirmed || is_reported;
    TrackUpdate u{m.id, m.box, t.confirmed, 0};
    if (!t.entries.empty()) {
      const TrackEntry last = t.entries.back();
      const int missing = frame - last.frame - 1;
      if (missing > 0 && missing <= options_.fill_gaps) {
        for (int f = last.frame + 1; f < frame; ++f)
          t.entries.push_back({f, interpolate_box(last.box, m.box, double(f - last.frame) / double(frame - last.frame)), true});
        u.filled = missing;
      }
    }
    t.entries.push_back({frame, m.box, false});
    updates_.push_back(u);
  }
  if (options_.retain > 0) {
    // SORT deletes a track after max_age missed frames, so one not matched for longer is over.
    const int over = frame - options_.sort.max_age - 1;
    for (auto it = tracks_.begin(); it != tracks_.end();) {
      Built& t = it->second;
      if (!t.entries.empty() && t.entries.back().frame < over) {
        it = tracks_.erase(it);
        continue;
      }
      const auto extra = static_cast<std::ptrdiff_t>(t.entries.size()) - options_.retain;
      if (extra > 0) {
        t.entries.erase(t.entries.begin(), t.entries.begin() + extra);
        t.dropped += static_cast<int>(extra);
      }
      ++it;
    }
  }
  return updates_;
}

const std::vector<TrackEntry>& TrackBuilder::entries(int id) const {
  const auto it = tracks_.find(id);
  if (it == tracks_.end()) throw std::out_of_range(fmt::format("TrackBuilder: no track {}", id));
  return it->second.entries;
}

void TrackBuilder::set_flow(int id, int frame, const FlowFeature& flow) {
  const auto it = tracks_.find(id);
  if (it == tracks_.end()) throw std::out_of_range(fmt::format("TrackBuilder: no track {}", id));
  auto& entries = it->second.entries;
  // Usually one of the last few.
  for (auto e = entries.rbegin(); e != entries.rend(); ++e)
    if (e->frame == frame) {
      e->flow = flow;
      e->has_flow = true;
      return;
    }
  throw std::out_of_range(fmt::format("TrackBuilder: track {} has no box at frame {}", id, frame));
}

std::vector<Track> TrackBuilder::finish(int min_frames) const {
  std::vector<Track> out;
  for (const auto& [id, t] : tracks_) {
    if (!t.confirmed || static_cast<int>(t.entries.size()) + t.dropped < std::max(1, min_frames)) continue;
    Track track;
    track.id = id;
    bool all_flow = !t.entries.empty();
    bool any_filled = false;
    for (const TrackEntry& e : t.entries) {
      track.frames.push_back(e.frame);
      track.boxes.push_back(e.box);
      all_flow = all_flow && e.has_flow;
      any_filled = any_filled || e.interpolated;
    }
    if (any_filled)
      for (const TrackEntry& e : t.entries) track.interpolated.push_back(e.interpolated ? 1 : 0);
    if (all_flow)
      for (const TrackEntry& e : t.entries) track.flow.push_back(e.flow);
    out.push_back(std::move(track));
  }
  return out;
}

std::vector<std::uint8_t> fill_track_gaps(Trajectory& t, int max_gap) {
  std::vector<std::uint8_t> interpolated(t.frames.size(), 0);
  if (max_gap <= 0 || t.frames.size() < 2) return interpolated;
  Trajectory filled{t.id, {t.frames.front()}, {t.boxes.front()}};
  interpolated.assign(1, 0);
  for (std::size_t j = 1; j < t.frames.size(); ++j) {
    const int a = t.frames[j - 1], b = t.frames[j], missing = b - a - 1;
    if (missing > 0 && missing <= max_gap)
      for (int f = a + 1; f < b; ++f) {
        filled.frames.push_back(f);
        filled.boxes.push_back(interpolate_box(t.boxes[j - 1], t.boxes[j], double(f - a) / double(b - a)));
        interpolated.push_back(1);
      }
    filled.frames.push_back(b);
    filled.boxes.push_back(t.boxes[j]);
    interpolated.push_back(0);
  }
  t = std::move(filled);
  return interpolated;
}

std::vector<Trajectory> track_detections(const std::vector<Detection>& detections, int first_frame,
                                         int last_frame, const SortOptions& options, bool backfill) {
  std::map<int, std::vector<const Detection*>> by_frame;
  for (const Detection& d : detections) by_frame[d.frame].push_back(&d);
  TrackBuilder builder({options, backfill, /*fill_gaps=*/0, /*retain=*/0});
  for (int frame = first_frame; frame <= last_frame; ++frame) {
    std::vector<Box> boxes;
    std::vector<double> scores;
    if (auto it = by_frame.find(frame); it != by_frame.end())
      for (const Detection* d : it->second) {
        boxes.push_back(d->box);
        scores.push_back(d->score);
      }
    builder.update(frame, boxes, scores);
  }
  std::vector<Trajectory> result;
  for (Track& t : builder.finish(1)) result.push_back({t.id, std::move(t.frames), std::move(t.boxes)});
  return result;
}

}  // namespace fvl::perception

#include "fvl/pipeline/run.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

#include <fmt/format.h>

#include "fvl/core/progress.hpp"
#include "fvl/core/stop.hpp"

namespace fvl::pipeline {

using Clock = std::chrono::steady_clock;

Sink::~Sink() = default;
void Sink::begin(const RunInfo&) {}
void Sink::end(const RunStats&) {}

Predictors::Predictors(const PredictOptions& o, const VideoInfo& video) {
  OnlineOptions oo;
  oo.width = video.width;
  oo.height = video.height;
  oo.history = o.history;
  oo.warm_up = o.warm_up;
  oo.ego = o.ego;
  oo.ego_model = o.ego_model;
  oo.max_gap = o.max_gap;
  oo.samples = o.samples;
  oo.sample_seed = o.sample_seed;
  oo.precision = o.precision;
  for (const auto& m : o.models) {
    online_.emplace_back(m, oo);
    past_ = std::max(past_, online_.back().past());
    future_ = std::max(future_, online_.back().future());
  }
  out_.resize(online_.size());
}

bool Predictors::needs_flow() const {
  return std::any_of(online_.begin(), online_.end(), [](const OnlinePredictor& p) { return p.needs_flow(); });
}
bool Predictors::needs_planned_ego() const {
  return std::any_of(online_.begin(), online_.end(), [](const OnlinePredictor& p) { return p.needs_planned_ego(); });
}
bool Predictors::needs_ego_pose() const {
  return std::any_of(online_.begin(), online_.end(), [](const OnlinePredictor& p) { return p.needs_ego_pose(); });
}

std::vector<std::string> Predictors::legend() const {
  std::vector<std::string> names;
  for (const OnlinePredictor& p : online_)
    names.push_back(p.ego_label().empty() ? p.name() : p.name() + " (" + p.ego_label() + ")");
  return names;
}

const std::vector<const OnlinePredictions*>& Predictors::step(const Perceived& p) {
  OnlineFrame& f = frame_;
  f.number = p.frame.number;
  f.tracks.clear();
  f.flow.clear();
  f.filled_flow.clear();
  // O_t goes with the frame when every track has it (a model that reads it then finds it).
  const bool flow = std::all_of(p.tracks.begin(), p.tracks.end(), [](const LiveTrack& t) {
    return t.flow.has_value() && t.filled_flow.size() == t.filled.size();
  });
  for (const LiveTrack& t : p.tracks) {
    f.tracks.push_back({t.id, t.box, t.filled});
    if (flow) {
      f.flow.push_back(*t.flow);
      f.filled_flow.push_back(t.filled_flow);
    }
  }
  f.planned_ego = p.planned;
  f.ego_pose = p.pose;
  f.skipped_poses = p.skipped_poses;
  for (std::size_t m = 0; m < online_.size(); ++m) out_[m] = &online_[m].step(f);
  return out_;
}

std::string RunStats::summary() const {
  return fmt::format("{} frames in {:.1f} s: {:.1f} frames/s, latency p50 {:.0f} ms, p95 {:.0f} ms, max {:.0f} ms; {} "
                     "dropped",
                     frames, seconds, fps(), 1000 * latency_p50, 1000 * latency_p95, 1000 * latency_max, dropped);
}

namespace {

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  // Nearest rank: the smallest value with at least q of the values at or below it.
  const auto rank = static_cast<std::size_t>(std::ceil(q * static_cast<double>(v.size())));
  return v[std::clamp<std::size_t>(rank, 1, v.size()) - 1];
}

}  // namespace

RunStats run(Perceiver& in, Predictors* predictors, std::span<Sink* const> sinks, Progress* progress) {
  RunInfo info;
  info.video = in.video();
  if (predictors) {
    info.models = predictors->legend();
    for (std::size_t m = 0; m < predictors->size(); ++m) info.model_names.push_back(predictors->at(m).name());
    info.past = predictors->past();
    info.future = predictors->future();
  }
  info.live = in.live();
  RunStats stats;
  std::vector<double> latencies;
  const auto t0 = Clock::now();
  auto finish = [&] {
    stats.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
    stats.dropped = in.dropped();
    stats.ended_early = in.ended_early();
    stats.latency_p50 = percentile(latencies, 0.5);
    stats.latency_p95 = percentile(latencies, 0.95);
    stats.latency_max = latencies.empty() ? 0 : *std::max_element(latencies.begin(), latencies.end());
  };
  std::size_t begun = 0;
  try {
    for (Sink* s : sinks) {
      s->begin(info);
      ++begun;
    }
    static const std::vector<const OnlinePredictions*> kNone;
    int dropped = 0;
    while (true) {
      if (stop_requested()) {
        stats.stopped = true;
        in.stop();
        break;
      }
      std::optional<Perceived> p = in.next();
      if (!p) break;
      p->dropped_before = in.dropped() - dropped;
      dropped = in.dropped();
      const auto& preds = predictors ? predictors->step(*p) : kNone;
      const double latency = std::chrono::duration<double>(Clock::now() - p->frame.arrival).count();
      latencies.push_back(latency);
      for (const OnlinePredictions* x : preds) stats.predictions += static_cast<std::int64_t>(x->size());
      const FrameOutput out{*p, preds, latency};
      for (Sink* s : sinks) s->frame(out);
      ++stats.frames;
      if (progress)
        progress->advance(1, fmt::format("{} tracks, {:.0f} ms", p->tracks.size(), 1000 * latency));
    }
  } catch (...) {
    stats.failed = true;
    finish();
    // What the sinks hold is ended whole; the error is the run's, not theirs.
    for (std::size_t i = 0; i < begun; ++i) try {
        sinks[i]->end(stats);
      } catch (...) {
      }
    throw;
  }
  finish();
  for (Sink* s : sinks) s->end(stats);
  return stats;
}

}  // namespace fvl::pipeline

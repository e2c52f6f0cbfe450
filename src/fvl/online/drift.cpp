#include "fvl/online/drift.hpp"

#include <algorithm>
#include <map>

#include "fvl/core/error.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/online/online_predictor.hpp"
#include "fvl/online/replay.hpp"

namespace fvl {

nlohmann::json OnlineDrift::to_json() const {
  return {{"model", model},
          {"predictions", predictions},
          {"window", {{"fde", window_fde}, {"ade", window_ade}}},
          {"streaming", {{"fde", streaming_fde}, {"ade", streaming_ade}}},
          {"fde_difference", streaming_fde - window_fde},
          {"ade_difference", streaming_ade - window_ade},
          {"gap_final_mean_px", gap_final_mean},
          {"gap_final_max_px", gap_final_max}};
}

namespace {
bool interpolated_at(const Track& t, int frame) {
  const auto it = std::lower_bound(t.frames.begin(), t.frames.end(), frame);
  return it != t.frames.end() && *it == frame && t.is_interpolated(static_cast<std::size_t>(it - t.frames.begin()));
}
}  // namespace

OnlineDrift measure_online_drift(const std::shared_ptr<Predictor>& model, const TrackSet& set, Progress* progress) {
  OnlineDrift out;
  out.model = model->name();
  double window_final = 0, window_mean = 0, streaming_final = 0, streaming_mean = 0, gap = 0;
  for (const VideoInfo& video : set.videos) {
    std::vector<const Track*> tracks;
    std::vector<Track> copies;
    for (const Track& t : set.tracks)
      if (t.video == video.name) tracks.push_back(&t), copies.push_back(t);
    if (tracks.empty()) continue;
    const auto [first, last] = frame_range(tracks);
    OnlineOptions options;
    options.width = video.width;
    options.height = video.height;
    options.history = HistoryMode::Window;
    OnlinePredictor window(model, options);
    const int delta = window.future();
    VideoReplay replay(tracks, video_poses(copies, first, last), first, last, delta);
    options.max_gap = replay.max_gap();  // tracks go on over their filled gaps, as the windows do
    window = OnlinePredictor(model, options);
    options.history = HistoryMode::Streaming;
    OnlinePredictor streaming(model, options);
    std::map<int, const Track*> by_id;
    for (const Track* t : tracks) by_id[t->id] = t;
    while (const auto frame = replay.next()) {
      const OnlinePredictions& w = window.step(*frame);
      const OnlinePredictions& s = streaming.step(*frame);
      for (std::size_t k = 0; k < w.size(); ++k) {
        const int id = w.ids[k];
        const int j = s.index_of(id);
        if (j < 0 || interpolated_at(*by_id.at(id), frame->number)) continue;
        const auto truth = replay.history(id, frame->number, 1, delta).future;
        if (static_cast<int>(truth.size()) != delta) continue;
        const auto pw = w.boxes_of(k), ps = s.boxes_of(static_cast<std::size_t>(j));
        double sum_w = 0, sum_s = 0;
        for (int i = 0; i < delta; ++i) {
          sum_w += center_distance(pw[i], truth[i]);
          sum_s += center_distance(ps[i], truth[i]);
        }
        window_final += center_distance(pw[delta - 1], truth[delta - 1]);
        streaming_final += center_distance(ps[delta - 1], truth[delta - 1]);
        window_mean += sum_w / delta;
        streaming_mean += sum_s / delta;
        const double g = center_distance(pw[delta - 1], ps[delta - 1]);
        gap += g;
        out.gap_final_max = std::max(out.gap_final_max, g);
        ++out.predictions;
      }
      if (progress) progress->advance(1);
    }
  }
  if (out.predictions > 0) {
    const double n = static_cast<double>(out.predictions);
    out.window_fde = window_final / n;
    out.window_ade = window_mean / n;
    out.streaming_fde = streaming_final / n;
    out.streaming_ade = streaming_mean / n;
    out.gap_final_mean = gap / n;
  }
  return out;
}

}  // namespace fvl

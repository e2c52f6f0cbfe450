#include "fvl/pipeline/extract.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <mutex>

#include <fmt/format.h>
#include <opencv2/core/utility.hpp>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/core/jobs.hpp"
#include "fvl/core/lock.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/core/stop.hpp"
#include "fvl/data/store.hpp"
#include "fvl/pipeline/run.hpp"

namespace fvl::pipeline {

namespace fs = std::filesystem;

namespace {

// The extraction's only per-frame work beyond the perception: the kill point of the reliability
// tests (a crash mid-video must leave the store as it was).
class KillPointSink : public Sink {
 public:
  void frame(const FrameOutput&) override { kill_point("extract frame"); }
};

}  // namespace

ExtractedVideo extract_video(const perception::VideoInput& input, const perception::ExtractOptions& options,
                             Progress* progress, bool concurrent) {
  PerceptionOptions po;
  po.extract = options;
  po.concurrent = concurrent;
  po.keep_tracks = true;
  LivePerception in(input, po);
  if (progress && in.frame_count()) progress->set_total(*in.frame_count());
  KillPointSink kill;
  Sink* sinks[] = {&kill};
  const RunStats stats = run(in, nullptr, sinks, progress);
  if (stats.stopped) throw Stopped(stop_signal(), fmt::format("stopped at frame {} of {}", stats.frames, input.name));
  return in.finish();
}

// The store's record of the settings its videos were extracted with, extract.json (a shard's
// extract.<part>.json): written with the run's first video, checked by every later run that would
// add to a store holding videos. Every writer's record is checked, so shards run with other
// settings are refused too. --replace redoes the run's videos and records its settings.
namespace {
fs::path settings_file(const fs::path& store_dir, const std::string& store_part) {
  return store_dir / (store_part.empty() ? "extract.json" : "extract." + store_part + ".json");
}
}  // namespace

void record_extraction_settings(const fs::path& store_dir, const std::string& store_part, const nlohmann::json& settings) {
  const nlohmann::json record{{"format", "fvl-extract-settings"}, {"settings", settings}};
  write_file_atomic(settings_file(store_dir, store_part), record.dump(2) + "\n");
}

void check_extraction_settings(const fs::path& store_dir, const nlohmann::json& now, bool replace) {
  using nlohmann::json;
  if (!replace && is_track_store(store_dir)) {
    for (const auto& e : fs::directory_iterator(store_dir)) {
      const std::string name = e.path().filename().string();
      if (!e.is_regular_file() || name.rfind("extract", 0) != 0 || e.path().extension() != ".json") continue;
      json before;
      try {
        before = json::parse(read_file(e.path())).value("settings", json());
      } catch (const json::exception& x) {
        throw InputError(e.path().string(), std::string("not valid JSON: ") + x.what());
      }
      if (before == now) continue;
      std::string first = "settings";
      for (const auto& [key, value] : now.items())
        if (!before.is_object() || !before.contains(key) || before.at(key) != value) {
          first = key;
          break;
        }
      const std::string then = before.is_object() && before.contains(first) ? before.at(first).dump() : "?";
      throw InputError(e.path().string(),
                       fmt::format("the store's videos were extracted with other settings ({}: {} then, {} now): "
                                   "extract into another `out`, or redo them (`replace`)",
                                   first, then, now.contains(first) ? now.at(first).dump() : "?"));
    }
  }
}


void store_video(const fs::path& store_dir, const ExtractedVideo& video, const perception::ExtractOptions& options,
                 bool replace) {
  const OutputLock lock(store_dir, "");
  remove_stale_temp_files(store_dir);
  const nlohmann::json settings = perception::extraction_settings(options);
  check_extraction_settings(store_dir, settings, replace);
  TrackStoreWriter writer(store_dir, "");
  writer.add_video(video.info, video.tracks, replace);
  record_extraction_settings(store_dir, "", settings);
}

std::vector<VideoOutcome> run_extraction(const std::vector<perception::VideoInput>& videos,
                                         const perception::ExtractOptions& options,
                                         const fs::path& store_dir, int jobs, bool replace,
                                         const std::string& store_part) {
  const OutputLock lock(store_dir, store_part);
  remove_stale_temp_files(store_dir);
  const nlohmann::json settings = perception::extraction_settings(options);
  check_extraction_settings(store_dir, settings, replace);
  TrackStoreWriter writer(store_dir, store_part);
  bool recorded = false;  // the settings file, written with the first video (under store_mutex)
  std::vector<VideoOutcome> outcomes(videos.size());
  std::atomic<int> stopped_by{0};  // the signal of a stop request (core/stop.hpp)
  std::mutex store_mutex;
  jobs = job_threads(static_cast<int>(videos.size()), jobs);
  // Parallel videos each get one OpenCV thread; a single video gets them all.
  const int cv_threads = cv::getNumThreads();
  if (jobs > 1) cv::setNumThreads(1);

  // A video's failure is its outcome, not an exception: the other videos go on.
  run_jobs(static_cast<int>(videos.size()), jobs, [&](int index) {
    if (stop_requested()) return;
    const auto i = static_cast<std::size_t>(index);
    const perception::VideoInput& v = videos[i];
    VideoOutcome& o = outcomes[i];
    o.name = v.name;
    {
      std::lock_guard lock(store_mutex);
      if (!replace && writer.has_video(v.name)) {
        o.status = VideoOutcome::Skipped;
        o.message = "already in the store";
        return;
      }
    }
    const auto t0 = std::chrono::steady_clock::now();
    try {
      Progress bar(v.name, 0, "frames");
      ExtractedVideo r = extract_video(v, options, &bar);
      bar.finish(fmt::format("{} tracks", r.tracks.size()));
      {
        std::lock_guard lock(store_mutex);
        writer.add_video(r.info, r.tracks, replace);
        if (!recorded) {
          record_extraction_settings(store_dir, store_part, settings);
          recorded = true;
        }
      }
      o.status = VideoOutcome::Done;
      o.tracks = static_cast<int>(r.tracks.size());
      o.frames = r.frames;
      o.message = fmt::format("{} tracks, ego: {}{}, camera: {}", r.tracks.size(), r.ego_source,
                              r.vo_held_frames ? fmt::format(" ({} frames held)", r.vo_held_frames) : "",
                              r.camera_source);
      if (options.detector)
        o.message += fmt::format(", {} detections ({:.1f} ms a frame)", r.detections,
                                 1000 * r.seconds.detect / std::max(1, o.frames));
      o.stages = r.seconds;
    } catch (const Stopped& e) {
      o.status = VideoOutcome::Failed;
      o.message = "stopped";
      stopped_by = e.signal();
    } catch (const std::exception& e) {
      o.status = VideoOutcome::Failed;
      o.message = e.what();
    }
    o.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  });
  cv::setNumThreads(cv_threads);
  if (stop_requested()) {
    const auto done = std::count_if(outcomes.begin(), outcomes.end(), [](const VideoOutcome& o) {
      return !o.name.empty() && o.status != VideoOutcome::Failed;  // (an outcome never reached has no name)
    });
    throw Stopped(stopped_by ? stopped_by.load() : stop_signal(),
                  fmt::format("{} of {} videos are in the store {}; run the same command again to extract the rest",
                              done, videos.size(), store_dir.string()));
  }
  return outcomes;
}


}  // namespace fvl::pipeline

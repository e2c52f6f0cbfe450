#include "fvl/pipeline/predict.hpp"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "fvl/core/error.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/core/setting.hpp"
#include "fvl/core/stop.hpp"
#include "fvl/data/detections.hpp"
#include "fvl/data/store.hpp"
#include "fvl/perception/frame_source.hpp"
#include "fvl/pipeline/extract.hpp"
#include "fvl/pipeline/replay.hpp"

namespace fvl::pipeline {

namespace fs = std::filesystem;

int longest_future(const std::vector<std::shared_ptr<Predictor>>& models) {
  int delta = 0;
  for (const auto& m : models) delta = std::max(delta, m->trained_future() > 0 ? m->trained_future() : 10);
  return delta;
}

bool drive_has_ego(const DriveFiles& files) {
  if (!files.store.empty()) {
    const TrackSet set = read_track_store(files.store);
    return !set.tracks.empty() &&
           std::all_of(set.tracks.begin(), set.tracks.end(), [](const Track& t) { return t.has_ego(); });
  }
  return !files.poses.empty() || files.detections.empty();
}

namespace {

bool reads_flow(const PredictOptions& p) {
  return std::any_of(p.models.begin(), p.models.end(), [](const auto& m) { return m->uses_flow(); });
}

// The tracks of a track store's video, its flow checked for the models that read it.
std::unique_ptr<StoreReplay> replay_store(const DriveFiles& files, const PredictOptions& p) {
  if (!is_track_store(files.store)) throw InputError(files.store.string(), "the track store (`store`) is not one: no store.json");
  TrackSet set = read_track_store(files.store);
  const std::string where = (files.store / "store.json").string();
  if (files.video.empty() && set.videos.size() != 1)
    throw InputError(where, fmt::format("the store holds {} videos: name one (`video_name`)", set.videos.size()));
  const VideoInfo* v = set.find_video(files.video.empty() ? set.videos.front().name : files.video);
  if (!v) throw InputError(where, fmt::format("no video '{}' in the store", files.video));
  VideoInfo video = *v;
  if (files.fps > 0) video.fps = files.fps;
  apply_flow_convention(set, reads_flow(p), files.store);
  std::vector<Track> tracks;
  for (Track& t : set.tracks)
    if (t.video == video.name) tracks.push_back(std::move(t));
  if (tracks.empty()) throw InputError(where, fmt::format("video '{}' has no tracks", video.name));
  const bool ego = std::all_of(tracks.begin(), tracks.end(), [](const Track& t) { return t.has_ego(); });
  for (const auto& m : p.models)
    if (m->uses_ego() && !ego)
      throw InputError(where, fmt::format("{} reads the ego-motion of the camera car, but video '{}' has no ego "
                                          "poses in the store (extract it with visual odometry, `ego=vo`, or the car's `odometry`)",
                                          m->name(), video.name));
  return std::make_unique<StoreReplay>(video, std::move(tracks), files.frames, longest_future(p.models));
}

}  // namespace

DriveResult predict_drive(const DriveFiles& files, PredictOptions predict, PictureOptions pictures,
                          const perception::ExtractOptions& perception, const std::vector<Sink*>& extra,
                          Progress* progress) {
  if (predict.models.empty()) throw InputError(setting("model"), "no model given");
  if (files.fps < 0 || !std::isfinite(files.fps))
    throw InputError(setting("fps"), fmt::format("the frame rate must be positive, got {}", files.fps));
  if (!files.store.empty() && (!files.detections.empty() || !files.poses.empty()))
    throw InputError(setting("store"), "the store holds the tracks and ego poses: give no `detections` or `poses` with it");
  const bool detect = files.store.empty() && files.detections.empty();
  if (detect && !files.poses.empty())
    throw InputError(setting("poses"), "needs `detections` (or `store`): without them the video is extracted here with "
                                    "visual odometry; for the car's own odometry extract a track store with its "
                                    "`odometry` first, then give the `store`");
  if (files.frames.empty() && files.store.empty()) throw InputError(setting("frames"), "give the frames (a folder of images or a video file)");

  std::unique_ptr<Perceiver> in;
  LivePerception* live = nullptr;
  perception::ExtractOptions x = perception;
  if (!files.store.empty()) {
    auto replay = replay_store(files, predict);
    predict.max_gap = replay->max_gap();
    in = std::move(replay);
  } else {
    perception::VideoInput v;
    v.frames = files.frames;
    v.name = files.video.empty() ? perception::default_video_name(files.frames) : files.video;
    if (!files.camera.empty()) v.camera = files.camera;
    if (files.fps > 0) v.fps = files.fps;
    v.detections = files.detections;
    if (!detect) x.detector.reset();
    else if (!x.detector) throw InputError(setting("detector"), "no detector to find the vehicles with");
    x.source = "predict";
    PerceptionOptions pp;
    pp.extract = x;
    pp.flow = detect || reads_flow(predict);
    pp.plan_frames = longest_future(predict.models);
    pp.poses_by_frame = files.poses;
    pp.keep_tracks = detect;
    if (!detect) {
      const auto boxes = read_detections(files.detections);
      pp.tracked_input = std::any_of(boxes.begin(), boxes.end(), [](const Detection& d) { return d.id >= 0; });
      pp.extract.ego = files.poses.empty() ? perception::EgoSource::None : perception::EgoSource::Odometry;
      for (const auto& m : predict.models)
        if (m->uses_ego() && files.poses.empty())
          throw InputError(setting("poses"), m->name() + " reads the ego-motion of the camera car: give its poses (a "
                                                  "'frame yaw x z' file such as the simulator's ego_poses.txt, or "
                                                  "KITTI oxts), or use a model without E");
    }
    predict.max_gap = pp.tracked_input ? 0 : x.fill_gaps;
    auto lp = std::make_unique<LivePerception>(v, pp);
    live = lp.get();
    in = std::move(lp);
  }
  if (!files.truth.empty()) {
    pictures.truth = PictureOptions::Truth::Matched;
    pictures.truth_tracks = tracks_from_detections(read_detections(files.truth), in->video(), files.truth.string());
  }
  pictures.max_gap = predict.max_gap;
  Predictors predictors(predict, in->video());
  PredictionFiles out(pictures);
  std::vector<Sink*> sinks{&out};
  sinks.insert(sinks.end(), extra.begin(), extra.end());
  std::unique_ptr<Progress> own;
  if (!progress) {
    own = std::make_unique<Progress>("predict " + in->video().name, in->frame_count().value_or(0), "frames");
    progress = own.get();
  }
  DriveResult r;
  r.stats = run(*in, &predictors, sinks, progress);
  r.pictures = out.result();
  if (own) own->finish();
  if (r.stats.stopped)
    throw Stopped(stop_signal(), fmt::format("predictions stopped at frame {}; the {} frames drawn so far, their video "
                                             "and predictions.csv are in {}",
                                             r.stats.frames, r.pictures.frames, pictures.out.string()));
  if (live && detect) {
    r.extracted = live->finish();
    r.store = pictures.out / "store";
    store_video(r.store, *r.extracted, x, /*replace=*/true);
  }
  return r;
}

}  // namespace fvl::pipeline

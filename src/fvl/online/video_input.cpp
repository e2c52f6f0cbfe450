#include "fvl/online/video_input.hpp"

#include <algorithm>
#include <cmath>
#include <set>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "fvl/core/error.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/data/store.hpp"
#include "fvl/online/online_predictor.hpp"
#include "fvl/perception/flow.hpp"
#include "fvl/perception/frame_source.hpp"
#include "fvl/perception/odometry.hpp"
#include "fvl/perception/roi_pool.hpp"
#include "fvl/perception/tracker.hpp"

namespace fvl {

namespace fs = std::filesystem;

std::vector<Track> tracks_from_detections(const std::vector<Detection>& detections, const VideoInfo& video,
                                          const std::string& where) {
  std::map<int, std::map<int, Box>> by_id;  // id -> frame -> box
  for (const Detection& d : detections) {
    if (d.id < 0)
      throw InputError(where, fmt::format("frame {}: a detection without a track id (-1). These boxes need tracking "
                                          "first (SORT, `fvl extract`); `fvl predict` takes boxes with track ids, "
                                          "e.g. MOT ground truth (gt.txt) or a tracker's output",
                                          d.frame));
    const auto [it, inserted] = by_id[d.id].emplace(d.frame, d.box);
    if (!inserted) throw InputError(where, fmt::format("frame {}: track {} has two boxes", d.frame, d.id));
  }
  std::vector<Track> tracks;
  for (const auto& [id, boxes] : by_id) {
    Track t;
    t.video = video.name;
    t.id = id;
    t.width = video.width;
    t.height = video.height;
    t.fps = video.fps;
    for (const auto& [f, b] : boxes) {
      t.frames.push_back(f);
      t.boxes.push_back(b);
    }
    tracks.push_back(std::move(t));
  }
  return tracks;
}

void attach_ego_poses(std::vector<Track>& tracks, const std::map<int, Pose2>& poses, const std::string& where) {
  for (Track& t : tracks) {
    t.ego.clear();
    for (int f : t.frames) {
      const auto it = poses.find(f);
      if (it == poses.end()) throw InputError(where, fmt::format("no ego pose for frame {} (track {})", f, t.id));
      t.ego.push_back(it->second);
    }
  }
}

FlowFeature pool_flow(const cv::Mat& flow, const Box& box, const RoiGridSpec& spec) {
  if (flow.type() != CV_32FC2 || flow.empty()) throw std::invalid_argument("pool_flow: needs a CV_32FC2 map");
  if (spec.cells != kFlowGrid) throw std::invalid_argument("pool_flow: O_t has 5 x 5 cells");
  return perception::roi_pool_feature(flow, box, spec);  // the one implementation of O_t
}

void compute_flow_features(std::vector<Track>& tracks, const std::map<int, fs::path>& frames, const fs::path& dir,
                           ProgressBar* progress) {
  perception::FrameSource source = perception::FrameSource::from_files(frames, dir);
  compute_flow_features(tracks, source, progress);
}

void compute_flow_features(std::vector<Track>& tracks, perception::FrameSource& frames, ProgressBar* progress) {
  // Which boxes each frame's flow feeds: (track, index).
  std::map<int, std::vector<std::pair<std::size_t, std::size_t>>> uses;
  for (std::size_t k = 0; k < tracks.size(); ++k) {
    tracks[k].flow.assign(tracks[k].size(), FlowFeature{});
    for (std::size_t i = 0; i < tracks[k].size(); ++i) uses[tracks[k].frames[i]].push_back({k, i});
  }
  const std::string dir = frames.path().string();
  auto has = [&](int f) { return frames.index_of(f) >= 0; };
  perception::FlowEstimator estimator;  // DIS medium, as fvl extract's default
  std::map<int, cv::Mat> cache;          // grey frames; each is used by two maps at most
  auto gray = [&](int f) -> cv::Mat {  // by value: cv::Mat shares its pixels, the cache may drop it
    if (auto it = cache.find(f); it != cache.end()) return it->second;
    if (!has(f)) throw InputError(dir, fmt::format("no image of frame {}", f));
    if (cache.size() > 2) cache.erase(cache.begin());
    return cache[f] = perception::to_gray8(frames.read_number(f));
  };
  for (const auto& [f, boxes] : uses) {
    // The map of frame f: the motion f-1 -> f (data/track.hpp); a frame without a predecessor
    // reuses the map of its successor, the pair (f, f+1), as the first frame of a video does.
    const bool has_previous = has(f - 1);
    if (!has_previous && !has(f + 1))
      throw InputError(dir, fmt::format("frame {} has no neighbour frame to compute its flow from", f));
    const int a = has_previous ? f - 1 : f, b = a + 1;
    const cv::Mat pa = gray(a), pb = gray(b);
    if (pa.size() != pb.size()) throw InputError(dir, fmt::format("frames {} and {} differ in size", a, b));
    const cv::Mat flow = estimator.causal_flow(pa, pb);
    for (auto [k, i] : boxes) tracks[k].flow[i] = pool_flow(flow, tracks[k].boxes[i]);
    if (progress) progress->advance(1);
  }
}

namespace {

// The tracks of a detection file: its ids, or SORT's online output (no back-filling of tentative
// frames, as the car would have tracked them) when the boxes carry none.
std::vector<Track> tracks_of_detections(const DriveFiles& files, const VideoInfo& video,
                                        const perception::FrameSource& frames) {
  if (files.detections.empty())
    throw InputError("--detections", "give the boxes (--detections FILE) or a track store (--store DIR)");
  auto detections = read_detections(files.detections);
  const int first = frames.numbers().front(), last = frames.numbers().back();
  for (const Detection& d : detections)
    if (d.frame < first || d.frame > last)
      throw InputError(files.detections.string(), fmt::format("a box in frame {}, outside the frames {}..{} of {}",
                                                              d.frame, first, last, files.frames.string()));
  const bool untracked = std::any_of(detections.begin(), detections.end(), [](const Detection& d) { return d.id < 0; });
  if (untracked && !detections.empty()) {
    if (!std::all_of(detections.begin(), detections.end(), [](const Detection& d) { return d.id < 0; }))
      throw InputError(files.detections.string(), "some boxes have track ids and some have none (-1): give either "
                                                  "tracked boxes or raw detections");
    const auto trajectories = perception::track_detections(detections, frames.numbers().front(), frames.numbers().back(),
                                                           perception::SortOptions{}, false);
    detections.clear();
    for (const auto& t : trajectories)
      for (std::size_t i = 0; i < t.frames.size(); ++i) {
        Detection d;
        d.frame = t.frames[i];
        d.id = t.id;
        d.box = t.boxes[i];
        detections.push_back(d);
      }
  }
  auto tracks = tracks_from_detections(detections, video, files.detections.string());
  if (tracks.empty()) throw InputError(files.detections.string(), "no boxes");
  return tracks;
}

}  // namespace

PictureResult predict_drive(const DriveFiles& files, const std::vector<std::shared_ptr<Predictor>>& models,
                            PictureOptions options, ProgressBar* progress) {
  if (models.empty()) throw InputError("--model", "no model given");
  if (files.fps < 0 || !std::isfinite(files.fps))
    throw InputError("--fps", fmt::format("must be positive, got {}", files.fps));
  // A video file, or the images of a folder by their frame numbers (gaps allowed).
  perception::FrameSource frames =
      perception::is_video_file(files.frames)
          ? perception::FrameSource::from_video(files.frames)
          : perception::FrameSource::from_files(perception::list_frame_images(files.frames), files.frames);
  VideoInfo video;
  video.name = files.video.empty() ? perception::default_video_name(files.frames) : files.video;
  video.width = frames.width();
  video.height = frames.height();
  video.fps = files.fps > 0 ? files.fps : frames.fps().value_or(10.0);
  video.source = "predict";
  std::vector<Track> tracks;
  bool store_flow = false;
  if (!files.store.empty()) {
    if (!files.detections.empty() || !files.poses.empty())
      throw InputError("--store", "the store holds the tracks and ego poses: give no --detections or --poses with it");
    TrackSet set = read_track_store(files.store);
    const std::string where = (files.store / "store.json").string();
    if (files.video.empty() && set.videos.size() != 1)
      throw InputError(where, fmt::format("the store holds {} videos: name one with --video-name", set.videos.size()));
    const VideoInfo* v = set.find_video(files.video.empty() ? set.videos.front().name : files.video);
    if (!v) throw InputError(where, fmt::format("no video '{}' in the store", files.video));
    if (v->width != video.width || v->height != video.height)
      throw InputError(files.frames.string(), fmt::format("the frames are {} x {}, the store's video '{}' {} x {}",
                                                         video.width, video.height, v->name, v->width, v->height));
    video.name = v->name;
    video.fps = files.fps > 0 ? files.fps : v->fps;
    bool flow_needed = false;
    for (const auto& m : models) {
      OnlineOptions oo;
      oo.width = video.width;
      oo.height = video.height;
    oo.ego = options.ego;
    oo.ego_model = options.ego_model;
      flow_needed = flow_needed || OnlinePredictor(m, oo).needs_flow();
    }
    apply_flow_convention(set, flow_needed, files.store);
    for (Track& t : set.tracks)
      if (t.video == video.name) tracks.push_back(std::move(t));
    if (tracks.empty()) throw InputError(where, fmt::format("video '{}' has no tracks", video.name));
    store_flow = std::all_of(tracks.begin(), tracks.end(), [](const Track& t) { return t.has_flow(); });
    const bool ego = std::all_of(tracks.begin(), tracks.end(), [](const Track& t) { return t.has_ego(); });
    for (const auto& m : models) {
      OnlineOptions oo;
      oo.width = video.width;
      oo.height = video.height;
    oo.ego = options.ego;
    oo.ego_model = options.ego_model;
      const OnlinePredictor probe(m, oo);
      if ((probe.needs_planned_ego() || probe.needs_ego_pose()) && !ego)
        throw InputError(where, fmt::format("{} reads the ego-motion of the camera car, but video '{}' has no ego "
                                            "poses in the store (fvl extract --ego vo or --odometry)",
                                            probe.name(), video.name));
    }
  } else {
    tracks = tracks_of_detections(files, video, frames);
  }

  bool flow = false;
  for (const auto& m : models) {
    OnlineOptions oo;
    oo.width = video.width;
    oo.height = video.height;
    oo.ego = options.ego;
    oo.ego_model = options.ego_model;
    const OnlinePredictor probe(m, oo);
    flow = flow || probe.needs_flow();
    if ((probe.needs_planned_ego() || probe.needs_ego_pose()) && files.store.empty() && files.poses.empty())
      throw InputError("--poses", probe.name() + " reads the ego-motion of the camera car: give its poses (a "
                                                 "'frame yaw x z' file such as the simulator's ego_poses.txt, or "
                                                 "KITTI oxts), or use a model without E");
  }
  if (!files.poses.empty()) attach_ego_poses(tracks, perception::read_ego_poses_by_frame(files.poses), files.poses.string());
  flow = flow && !store_flow;  // a store's O_t is used as extracted
  std::int64_t flow_frames = 0;
  if (flow) {
    std::set<int> used;
    for (const Track& t : tracks) used.insert(t.frames.begin(), t.frames.end());
    flow_frames = static_cast<std::int64_t>(used.size());
  }
  if (!files.truth.empty()) {
    options.truth = PictureOptions::Truth::Matched;
    options.truth_tracks = tracks_from_detections(read_detections(files.truth), video, files.truth.string());
  } else {
    // A store's tracks know their own future (the tracker's later boxes); detections do not.
    options.truth = files.store.empty() ? PictureOptions::Truth::None : PictureOptions::Truth::FromTracks;
  }
  std::int64_t draw_frames = 0;
  {
    int lo = tracks.front().frames.front(), hi = tracks.front().frames.back();
    for (const Track& t : tracks) lo = std::min(lo, t.frames.front()), hi = std::max(hi, t.frames.back());
    if (options.first) lo = std::max(lo, options.first);
    if (options.last) hi = std::min(hi, options.last);
    draw_frames = std::max(0, hi - lo + 1);
  }
  std::unique_ptr<ProgressBar> own;
  if (!progress) {
    own = std::make_unique<ProgressBar>("predict " + video.name, flow_frames + draw_frames, "frames");
    progress = own.get();
  }
  if (flow) {
    progress->set_status("flow");
    compute_flow_features(tracks, frames, progress);
  }
  progress->set_status("drawing");
  const auto load = [&](int number) { return frames.read_number(number); };
  auto result = draw_predictions(video, tracks, load, models, options, progress);
  if (own) own->finish();
  return result;
}

}  // namespace fvl

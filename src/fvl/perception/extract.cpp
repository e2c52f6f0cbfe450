#include "fvl/perception/extract.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <chrono>
#include <map>
#include <mutex>

#include <fmt/format.h>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/core/jobs.hpp"
#include "fvl/core/lock.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/core/stop.hpp"
#include "fvl/data/flo.hpp"
#include "fvl/data/store.hpp"
#include "fvl/data/video_folder.hpp"
#include "fvl/perception/frame_source.hpp"
#include "fvl/perception/roi_pool.hpp"

namespace fvl::perception {

namespace fs = std::filesystem;

EgoSource parse_ego_source(const std::string& s, const std::string& where) {
  if (s == "auto") return EgoSource::Auto;
  if (s == "odometry") return EgoSource::Odometry;
  if (s == "vo") return EgoSource::Vo;
  if (s == "none") return EgoSource::None;
  throw InputError(where, "unknown ego-motion source '" + s + "' (auto, odometry, vo, none)");
}

std::vector<std::uint8_t> fill_track_gaps(Trajectory& t, int max_gap) {
  std::vector<std::uint8_t> interpolated(t.frames.size(), 0);
  if (max_gap <= 0 || t.frames.size() < 2) return interpolated;
  Trajectory filled{t.id, {t.frames.front()}, {t.boxes.front()}};
  interpolated.assign(1, 0);
  for (std::size_t j = 1; j < t.frames.size(); ++j) {
    const int a = t.frames[j - 1], b = t.frames[j], missing = b - a - 1;
    if (missing > 0 && missing <= max_gap) {
      const Box& p = t.boxes[j - 1];
      const Box& q = t.boxes[j];
      for (int f = a + 1; f < b; ++f) {
        const double s = double(f - a) / double(b - a);
        filled.frames.push_back(f);
        filled.boxes.push_back({p.cx + s * (q.cx - p.cx), p.cy + s * (q.cy - p.cy), p.w + s * (q.w - p.w),
                                p.h + s * (q.h - p.h)});
        interpolated.push_back(1);
      }
    }
    filled.frames.push_back(b);
    filled.boxes.push_back(t.boxes[j]);
    interpolated.push_back(0);
  }
  t = std::move(filled);
  return interpolated;
}

namespace {
using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }
}  // namespace

StageSeconds& StageSeconds::operator+=(const StageSeconds& o) {
  detect += o.detect, read += o.read, track += o.track, flow += o.flow, pool += o.pool, vo += o.vo, total += o.total;
  return *this;
}

std::string stage_speed_summary(const StageSeconds& s, int frames) {
  const auto fps = [&](double seconds) {
    return seconds > 0 ? fmt::format("{:.1f}", frames / seconds) : std::string("-");
  };
  return fmt::format("detect {}, read {}, SORT {}, flow {}, O_t {}, VO {}; whole {} frames/s", fps(s.detect),
                     fps(s.read), fps(s.track), fps(s.flow), fps(s.pool), fps(s.vo), fps(s.total));
}

namespace {

// The boxes of every frame: detected, or read from the video's detections file (which must not
// name a frame the video does not have).
std::vector<Detection> video_detections(const VideoInput& input, const ExtractOptions& options,
                                        FrameSource& frames, ProgressBar* progress, ExtractedVideo& out) {
  const int first = frames.numbers().front(), last = frames.numbers().back();
  std::vector<Detection> detections;
  if (options.detector) {
    Detector detector(*options.detector);
    const auto t0 = Clock::now();
    detections = detect_frames(detector, frames, progress);
    out.seconds.detect = since(t0);
  } else {
    if (!fs::exists(input.detections)) throw InputError(input.detections.string(), "no such detections file");
    detections = read_detections(input.detections);
    for (const Detection& d : detections)
      if (d.frame < first || d.frame > last)
        throw InputError(input.detections.string(),
                         fmt::format("a detection in frame {}, outside the frames {}..{} of {}", d.frame, first, last,
                                     input.frames.string()));
  }
  out.detections = static_cast<int>(detections.size());
  return detections;
}

// SORT's tracks of the video (gaps filled), those long enough kept, and for each frame index the
// (kept track, position in it) pairs whose flow feature that frame gives.
struct VideoTracks {
  std::vector<Trajectory> all;
  std::vector<std::vector<std::uint8_t>> interpolated;  // per track of `all`
  std::vector<std::size_t> kept;                         // indices into `all`
  std::vector<std::vector<std::pair<int, int>>> at_frame;
};

VideoTracks track_video(const std::vector<Detection>& detections, int first, int last, int n,
                        const ExtractOptions& options) {
  VideoTracks v;
  v.all = track_detections(detections, first, last, options.sort, options.backfill);
  for (Trajectory& t : v.all) v.interpolated.push_back(fill_track_gaps(t, options.fill_gaps));
  for (std::size_t k = 0; k < v.all.size(); ++k)
    if (static_cast<int>(v.all[k].frames.size()) >= std::max(1, options.min_track_frames)) v.kept.push_back(k);
  v.at_frame.resize(static_cast<std::size_t>(n));
  for (std::size_t k = 0; k < v.kept.size(); ++k) {
    const Trajectory& t = v.all[v.kept[k]];
    for (std::size_t j = 0; j < t.frames.size(); ++j)
      v.at_frame[static_cast<std::size_t>(t.frames[j] - first)].push_back({static_cast<int>(k), static_cast<int>(j)});
  }
  return v;
}

// Where the car's ego-motion comes from: the odometry file's poses, visual odometry (scaled by
// the odometry's steps when there is a file), or none.
struct EgoInputs {
  EgoSource source = EgoSource::None;
  std::vector<Pose2> odometry;  // per frame, when read
  std::optional<VisualOdometry> vo;
};

EgoInputs ego_inputs(const VideoInput& input, const ExtractOptions& options, const CameraInfo& cam, int n,
                     ExtractedVideo& out) {
  EgoInputs e;
  e.source = options.ego;
  if (e.source == EgoSource::Auto) e.source = input.odometry ? EgoSource::Odometry : EgoSource::Vo;
  if (e.source == EgoSource::Odometry && !input.odometry)
    throw InputError(input.name, "--ego odometry needs an odometry file");
  const double pitch = cam.pitch_deg * M_PI / 180.0;
  const auto t0 = Clock::now();
  if (input.odometry && e.source != EgoSource::None) e.odometry = read_ego_poses(*input.odometry, n, cam.fps, pitch);
  out.seconds.vo += since(t0);
  if (e.source == EgoSource::Vo) {
    VoOptions vo_options = options.vo;
    if (input.camera) {
      vo_options.camera_height_m = cam.height_m;
      vo_options.pitch_rad = pitch;
    }
    e.vo.emplace(cam.camera, vo_options);
  }
  return e;
}

// The video's ego poses once every frame is in, and what they came from.
void finish_ego(const VideoInput& input, EgoInputs& e, ExtractedVideo& out) {
  if (e.vo) {
    out.ego = e.vo->ground_poses();
    for (const auto& s : e.vo->status()) out.vo_held_frames += s.kind == VoFrameStatus::Held;
    out.ego_source = "visual odometry" + std::string(e.odometry.empty() ? "" : " scaled by odometry");
  } else if (e.source == EgoSource::Odometry) {
    out.ego = e.odometry;
    out.ego_source = "odometry " + input.odometry->string();
  } else {
    out.ego_source = "none";
  }
}

// The kept tracks as the store holds them: boxes, the frames filled by interpolation, O_t and the
// ego pose of each frame.
void assemble_tracks(const VideoInput& input, VideoTracks& v, std::vector<std::vector<FlowFeature>>& flow, int n,
                     int first, ExtractedVideo& out) {
  for (std::size_t k = 0; k < v.kept.size(); ++k) {
    const Trajectory& t = v.all[v.kept[k]];
    Track track;
    track.video = input.name;
    track.id = t.id;
    track.width = out.info.width;
    track.height = out.info.height;
    track.fps = out.info.fps;
    track.frames = t.frames;
    track.boxes = t.boxes;
    const auto& filled = v.interpolated[v.kept[k]];
    if (std::find(filled.begin(), filled.end(), 1) != filled.end()) track.interpolated = filled;
    if (n > 1) track.flow = std::move(flow[k]);
    if (!out.ego.empty())
      for (int f : t.frames) track.ego.push_back(out.ego[static_cast<std::size_t>(f - first)]);
    out.tracks.push_back(std::move(track));
  }
}

}  // namespace

ExtractedVideo extract_video(const VideoInput& input, const ExtractOptions& options, ProgressBar* progress) {
  const auto t_start = Clock::now();
  ExtractedVideo out;
  FrameSource frames = FrameSource::open(input.frames);
  const int n = frames.size();
  out.frames = n;
  const int first = frames.numbers().front(), last = frames.numbers().back();
  const std::vector<Detection> detections = video_detections(input, options, frames, progress, out);

  auto t_read = Clock::now();
  cv::Mat current = frames.read(0, /*gray=*/true);
  out.seconds.read += since(t_read);
  const int width = current.cols, height = current.rows;
  CameraInfo cam = input.camera ? read_camera(*input.camera, width, height) : default_camera(width, height);
  if (input.fps) cam.fps = *input.fps;
  else if (frames.fps()) cam.fps = *frames.fps();
  if (!(cam.fps > 0)) throw InputError(input.name, fmt::format("the frame rate must be positive, got {}", cam.fps));
  out.camera_source = cam.source;
  out.info = {input.name, width, height, cam.fps, options.source, input.split};

  // Tracks first: SORT needs only the boxes.
  const auto t_track = Clock::now();
  VideoTracks tracks = track_video(detections, first, last, n, options);
  out.seconds.track = since(t_track);
  std::vector<std::vector<FlowFeature>> flow(tracks.kept.size());
  for (std::size_t k = 0; k < tracks.kept.size(); ++k) flow[k].resize(tracks.all[tracks.kept[k]].frames.size());
  EgoInputs ego = ego_inputs(input, options, cam, n, out);

  FlowEstimator estimator(options.flow);
  // The map of frame i (data/track.hpp): the motion from frame i-1 to frame i, on frame i.
  auto flow_of_frame = [&](int i, const cv::Mat& previous, const cv::Mat& current) -> cv::Mat {
    if (input.flow_dir) {
      const fs::path file = *input.flow_dir / (frames.stem(i) + ".flo");
      const auto t0 = Clock::now();
      cv::Mat f = read_flo(file);
      out.seconds.read += since(t0);
      if (f.cols != width || f.rows != height)
        throw InputError(file.string(), fmt::format("flow is {} x {}, the frames {} x {}", f.cols, f.rows, width, height));
      return f;
    }
    const auto t0 = Clock::now();
    cv::Mat f = estimator.causal_flow(previous, current);
    out.seconds.flow += since(t0);
    return f;
  };
  auto pool_frame = [&](int i, const cv::Mat& f) {
    const auto t0 = Clock::now();
    for (const auto& [k, j] : tracks.at_frame[static_cast<std::size_t>(i)])
      flow[k][j] = roi_pool_feature(f, tracks.all[tracks.kept[k]].boxes[j], options.roi);
    out.seconds.pool += since(t0);
  };

  if (ego.vo) {
    const auto t0 = Clock::now();
    ego.vo->add_frame(current);
    out.seconds.vo += since(t0);
  }
  if (progress) progress->advance(1);
  for (int i = 1; i < n; ++i) {
    throw_if_stop_requested("");
    kill_point("extract frame");
    t_read = Clock::now();
    cv::Mat next = frames.read(i, /*gray=*/true);  // InputError naming the frame if of another size
    out.seconds.read += since(t_read);
    const cv::Mat f = flow_of_frame(i, current, next);
    pool_frame(i, f);
    if (i == 1) pool_frame(0, f);  // the first frame has no predecessor: it reuses the pair (0, 1)
    if (ego.vo) {
      const auto t0 = Clock::now();
      std::optional<double> step;
      if (!ego.odometry.empty())
        step = std::hypot(ego.odometry[i].x - ego.odometry[i - 1].x, ego.odometry[i].z - ego.odometry[i - 1].z);
      ego.vo->add_frame(next, step);
      out.seconds.vo += since(t0);
    }
    current = std::move(next);
    if (progress) progress->advance(1);
  }

  finish_ego(input, ego, out);
  assemble_tracks(input, tracks, flow, n, first, out);
  out.seconds.total = since(t_start);
  return out;
}

nlohmann::json extraction_settings(const ExtractOptions& o) {
  using nlohmann::json;
  json detector = nullptr;  // detection files
  if (o.detector) {
    const DetectorOptions& d = *o.detector;
    detector = {{"model", d.model.filename().string()}, {"layout", to_string(d.layout)},
                {"input_size", d.input_size},          {"num_classes", d.num_classes},
                {"score_threshold", d.score_threshold}, {"nms_iou", d.nms_iou},
                {"classes", d.classes}};
  }
  const VoOptions& v = o.vo;
  return {{"sort", {{"iou_threshold", o.sort.iou_threshold}, {"min_hits", o.sort.min_hits},
                    {"max_age", o.sort.max_age}, {"min_score", o.sort.min_score},
                    {"report_detection_box", o.sort.report_detection_box}}},
          {"backfill", o.backfill},
          {"min_track_frames", o.min_track_frames},
          {"fill_gaps", o.fill_gaps},
          {"flow", flow_spec(o.flow)},
          {"roi", {{"context", o.roi.context}, {"cells", o.roi.cells}, {"samples", o.roi.samples}}},
          {"vo", {{"method", vo_method_name(v)}, {"features", v.features}, {"ratio", v.ratio},
                  {"corners", v.corners}, {"ransac_threshold_px", v.ransac_threshold_px},
                  {"min_inliers", v.min_inliers}, {"still_px", v.still_px}, {"max_hold", v.max_hold},
                  {"camera_height_m", v.camera_height_m}, {"pitch_rad", v.pitch_rad}}},
          {"ego", static_cast<int>(o.ego)},
          {"detector", detector}};
}

namespace {

// The store's record of the settings its videos were extracted with, extract.json (a shard's
// extract.<part>.json): written with the run's first video, checked by every later run that would
// add to a store holding videos. Every writer's record is checked, so shards run with other
// settings are refused too. --replace redoes the run's videos and records its settings.
fs::path settings_file(const fs::path& store_dir, const std::string& store_part) {
  return store_dir / (store_part.empty() ? "extract.json" : "extract." + store_part + ".json");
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
                                   "extract into another --out, or --replace to redo them",
                                   first, then, now.contains(first) ? now.at(first).dump() : "?"));
    }
  }
}

}  // namespace

std::vector<VideoInput> discover_videos(const fs::path& dir) {
  if (!fs::is_directory(dir)) throw InputError(dir.string(), "no such folder of videos");
  std::vector<VideoInput> out;
  std::vector<fs::path> subdirs;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_directory()) subdirs.push_back(e.path());
  std::sort(subdirs.begin(), subdirs.end());
  for (const fs::path& d : subdirs) {
    const VideoFolder folder{d};
    VideoInput v;
    v.name = d.filename().string();
    v.frames = folder.frames();
    if (!fs::is_directory(v.frames)) continue;  // not a video folder
    v.detections = folder.detections();
    v.odometry = folder.odometry();
    v.camera = folder.camera();
    v.flow_dir = folder.flow();
    out.push_back(std::move(v));
  }
  if (out.empty()) throw InputError(dir.string(), "no video folders (<video>/frames/) in it");
  return out;
}

std::vector<VideoOutcome> run_extraction(const std::vector<VideoInput>& videos, const ExtractOptions& options,
                                         const fs::path& store_dir, int jobs, bool replace,
                                         const std::string& store_part) {
  const OutputLock lock(store_dir, store_part);
  remove_stale_temp_files(store_dir);
  const nlohmann::json settings = extraction_settings(options);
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
    const VideoInput& v = videos[i];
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
      int total = 0;
      try {
        total = FrameSource::open(v.frames).size() * (options.detector ? 2 : 1);
      } catch (const InputError&) {
      }
      ProgressBar bar(v.name, total, "frames");
      ExtractedVideo r = extract_video(v, options, &bar);
      bar.finish(fmt::format("{} tracks", r.tracks.size()));
      {
        std::lock_guard lock(store_mutex);
        writer.add_video(r.info, r.tracks, replace);
        if (!recorded) {
          const nlohmann::json record{{"format", "fvl-extract-settings"}, {"settings", settings}};
          write_file_atomic(settings_file(store_dir, store_part), record.dump(2) + "\n");
          recorded = true;
        }
      }
      o.status = VideoOutcome::Done;
      o.tracks = static_cast<int>(r.tracks.size());
      o.frames = total / (options.detector ? 2 : 1);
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

}  // namespace fvl::perception

#include "fvl/sim/simulator.hpp"

#include <algorithm>
#include <chrono>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <set>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/core/jobs.hpp"
#include "fvl/core/lock.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/core/stop.hpp"
#include "fvl/data/dataset_stats.hpp"
#include "fvl/data/flo.hpp"
#include "fvl/data/store.hpp"
#include "fvl/data/video_folder.hpp"
#include "fvl/sim/motion_field.hpp"
#include "fvl/sim/render.hpp"

namespace fvl::sim {
namespace fs = std::filesystem;
using nlohmann::json;

std::string video_name(int index) { return fmt::format("sim{:04d}", index); }

json SimSettings::to_json() const {
  const CameraRigSpec& c = scenario.camera;
  json j{{"videos", videos},
          {"seed", seed},
          {"min_seconds", scenario.min_seconds},
          {"max_seconds", scenario.max_seconds},
          {"traffic_density", scenario.traffic_density},
          {"parked_fraction", scenario.parked_fraction},
          {"width", c.width},
          {"height", c.height},
          {"fps", c.fps},
          {"horizontal_fov_deg", c.horizontal_fov_deg},
          {"fx", c.fx},
          {"fy", c.fy},
          {"cx", c.cx},
          {"cy", c.cy},
          {"camera_height_m", c.height_m},
          {"pitch_deg", c.pitch_deg},
          {"brake_pitch_deg", c.brake_pitch_deg},
          {"vibration_deg", c.vibration_deg},
          {"min_box_width", visibility.min_width},
          {"min_box_height", visibility.min_height},
          {"min_visible", visibility.min_visible},
          {"det_jitter", noise.jitter},
          {"det_miss", noise.miss},
          {"det_false_positives", noise.false_positives},
          {"render", render},
          {"render_videos", render_videos},
          {"write_motion", write_motion},
          {"video", write_video},
          {"train_fraction", train_fraction}};
  // Written only when set, so that a folder simulated before the setting existed is still the same
  // settings (and a re-run resumes it).
  if (jpeg_quality > 0) j["jpeg_quality"] = jpeg_quality;
  return j;
}

void SimSettings::update_from_json(const json& j, const std::string& where) {
  if (!j.is_object()) throw InputError(where, "expected a JSON object of settings");
  CameraRigSpec& c = scenario.camera;
  const std::map<std::string, std::function<void(const json&)>> setters{
      {"videos", [&](const json& v) { videos = v.get<int>(); }},
      {"seed", [&](const json& v) { seed = v.get<std::uint64_t>(); }},
      {"min_seconds", [&](const json& v) { scenario.min_seconds = v.get<double>(); }},
      {"max_seconds", [&](const json& v) { scenario.max_seconds = v.get<double>(); }},
      {"traffic_density", [&](const json& v) { scenario.traffic_density = v.get<double>(); }},
      {"parked_fraction", [&](const json& v) { scenario.parked_fraction = v.get<double>(); }},
      {"width", [&](const json& v) { c.width = v.get<int>(); }},
      {"height", [&](const json& v) { c.height = v.get<int>(); }},
      {"fps", [&](const json& v) { c.fps = v.get<double>(); }},
      {"horizontal_fov_deg", [&](const json& v) { c.horizontal_fov_deg = v.get<double>(); }},
      {"fx", [&](const json& v) { c.fx = v.get<double>(); }},
      {"fy", [&](const json& v) { c.fy = v.get<double>(); }},
      {"cx", [&](const json& v) { c.cx = v.get<double>(); }},
      {"cy", [&](const json& v) { c.cy = v.get<double>(); }},
      {"camera_height_m", [&](const json& v) { c.height_m = v.get<double>(); }},
      {"pitch_deg", [&](const json& v) { c.pitch_deg = v.get<double>(); }},
      {"brake_pitch_deg", [&](const json& v) { c.brake_pitch_deg = v.get<double>(); }},
      {"vibration_deg", [&](const json& v) { c.vibration_deg = v.get<double>(); }},
      {"min_box_width", [&](const json& v) { visibility.min_width = v.get<double>(); }},
      {"min_box_height", [&](const json& v) { visibility.min_height = v.get<double>(); }},
      {"min_visible", [&](const json& v) { visibility.min_visible = v.get<double>(); }},
      {"det_jitter", [&](const json& v) { noise.jitter = v.get<double>(); }},
      {"det_miss", [&](const json& v) { noise.miss = v.get<double>(); }},
      {"det_false_positives", [&](const json& v) { noise.false_positives = v.get<double>(); }},
      {"render", [&](const json& v) { render = v.get<bool>(); }},
      {"render_videos", [&](const json& v) { render_videos = v.get<int>(); }},
      {"write_motion", [&](const json& v) { write_motion = v.get<bool>(); }},
      {"video", [&](const json& v) { write_video = v.get<bool>(); }},
      {"jpeg_quality", [&](const json& v) { jpeg_quality = v.get<int>(); }},
      {"train_fraction", [&](const json& v) { train_fraction = v.get<double>(); }},
  };
  for (const auto& [key, value] : j.items()) {
    const auto it = setters.find(key);
    if (it == setters.end()) throw InputError(where + ":" + key, "unknown setting");
    try {
      it->second(value);
    } catch (const json::exception& e) {
      throw InputError(where + ":" + key, std::string("wrong type: ") + e.what());
    }
  }
}

void SimSettings::validate(const std::string& where) const {
  auto fail = [&](const std::string& key, const std::string& msg) { throw InputError(where + ":" + key, msg); };
  if (videos < 1) fail("videos", "must be at least 1");
  if (!(scenario.min_seconds >= 2)) fail("min_seconds", "must be at least 2 s");
  if (!(scenario.max_seconds >= scenario.min_seconds)) fail("max_seconds", "must be at least min_seconds");
  if (scenario.max_seconds > 600) fail("max_seconds", "at most 600 s per video");
  if (!(scenario.traffic_density >= 0 && scenario.traffic_density <= 5)) fail("traffic_density", "must be in [0, 5]");
  if (!(scenario.parked_fraction >= 0 && scenario.parked_fraction <= 1)) fail("parked_fraction", "must be in [0, 1]");
  const CameraRigSpec& c = scenario.camera;
  if (c.width < 16 || c.width > 8192) fail("width", fmt::format("must be 16..8192 pixels, got {}", c.width));
  if (c.height < 16 || c.height > 8192) fail("height", fmt::format("must be 16..8192 pixels, got {}", c.height));
  if (!(c.fps > 0 && c.fps <= 100)) fail("fps", "must be in (0, 100]");
  if (!(c.horizontal_fov_deg > 10 && c.horizontal_fov_deg < 150)) fail("horizontal_fov_deg", "must be in (10, 150)");
  if (c.fx != 0 || c.fy != 0 || c.cx != 0 || c.cy != 0) {
    if (!(c.fx > 0 && c.fy > 0 && std::isfinite(c.fx) && std::isfinite(c.fy))) fail("fx", "focal lengths must be positive");
    if (!(c.cx > 0 && c.cx < c.width && c.cy > 0 && c.cy < c.height))
      fail("cx", "the principal point must lie inside the image");
    const double fov = c.intrinsics().horizontal_fov_deg();
    if (!(fov > 10 && fov < 150)) fail("fx", fmt::format("gives a horizontal field of view of {:.1f} deg, not in (10, 150)", fov));
  }
  if (!(c.height_m > 0.3 && c.height_m < 5)) fail("camera_height_m", "must be in (0.3, 5) m");
  if (!(std::abs(c.pitch_deg) < 30)) fail("pitch_deg", "must be within +-30 degrees");
  if (!(visibility.min_width >= 1 && visibility.min_height >= 1)) fail("min_box_height", "must be at least 1 px");
  if (!(visibility.min_visible >= 0 && visibility.min_visible <= 1)) fail("min_visible", "must be in [0, 1]");
  if (!(train_fraction > 0 && train_fraction <= 1)) fail("train_fraction", "must be in (0, 1] (1: every video trains)");
  if (render_videos < -1) fail("render_videos", "must be -1 (all) or a number of videos");
  if (jpeg_quality < 0 || jpeg_quality > 100) fail("jpeg_quality", "must be 0 (PNG frames) or a JPEG quality 1..100");
  noise.validate(where);
}

namespace {

using FrameHook = std::function<void(int k, const Scene& scene, const std::vector<Observation>& obs,
                                     const Scene* previous, const std::map<int, VehicleKind>& kinds)>;

std::vector<Track> process(const SimulatedVideo& video, const SimSettings& settings,
                           std::vector<std::vector<Observation>>* observations, const FrameHook& hook) {
  const CameraRigSpec& rig = settings.scenario.camera;
  const PinholeCamera K = rig.intrinsics();
  const std::string name = video_name(video.index);
  const int n = static_cast<int>(video.frames.size());
  auto scene_of = [&](int k) {
    const FrameRecord& f = video.frames[static_cast<std::size_t>(k)];
    return Scene::build(video.world, f.vehicles, video.ego_id, f.camera, K, f.time);
  };
  std::map<int, Track> tracks;
  std::map<int, VehicleKind> kinds;
  for (const FrameRecord& f : video.frames)
    for (const VehicleSnapshot& v : f.vehicles) kinds[v.id] = v.body.kind;
  Scene prev, cur = scene_of(0), next;
  for (int k = 0; k < n; ++k) {
    const bool has_next = k + 1 < n;
    if (has_next) next = scene_of(k + 1);
    std::vector<Observation> obs = observe(cur, settings.visibility);
    const Pose2 ego = video.frames[static_cast<std::size_t>(k)].camera.pose2();
    for (const Observation& o : obs) {
      if (!o.kept) continue;
      Track& t = tracks[o.id];
      if (t.frames.empty()) {
        t.video = name;
        t.id = o.id;
        t.label = label_of(kinds[o.id]);
        t.width = rig.width;
        t.height = rig.height;
        t.fps = rig.fps;
      }
      t.frames.push_back(k + 1);
      t.boxes.push_back(o.box);
      t.ego.push_back(ego);
      // O_t: the motion t-1 -> t on frame t (data/track.hpp); the first frame reuses the pair
      // (1, 2); a one-frame video has no motion to measure.
      t.flow.push_back(k > 0 ? flow_feature(prev, cur, o.box)
                             : (has_next ? flow_feature(cur, next, o.box) : FlowFeature{}));
    }
    if (hook) hook(k, cur, obs, k > 0 ? &prev : nullptr, kinds);
    if (observations) {
      std::erase_if(obs, [](const Observation& o) { return !o.kept; });
      observations->push_back(std::move(obs));
    }
    prev = std::move(cur);
    cur = std::move(next);
  }
  std::vector<Track> out;
  for (auto& [id, t] : tracks) out.push_back(std::move(t));
  return out;
}

// Inside a video's staging folder, so not atomic and not flushed one by one (the folder is
// renamed into place whole).
void write_text_file(const fs::path& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f << text;
  f.flush();
  if (!f) throw InputError(path.string(), std::string("cannot write: ") + std::strerror(errno));
}

}  // namespace

std::vector<Track> tracks_of(const SimulatedVideo& video, const SimSettings& settings,
                             std::vector<std::vector<Observation>>* observations) {
  return process(video, settings, observations, nullptr);
}

VideoResult produce_video(const SimSettings& settings, int index, const fs::path& video_dir) {
  const SimulatedVideo video = simulate_video(settings.scenario, settings.seed, index);
  const CameraRigSpec& rig = settings.scenario.camera;
  const PinholeCamera K = rig.intrinsics();
  const bool files = settings.render && !video_dir.empty();
  VideoResult result;
  result.info.name = video_name(index);
  result.info.width = rig.width;
  result.info.height = rig.height;
  result.info.fps = rig.fps;
  result.info.source = "simulator";
  result.frames = static_cast<std::int64_t>(video.frames.size());

  fs::path staging;
  std::vector<Detection> detections, truth;
  Rng det_rng = Rng::stream(settings.seed, static_cast<std::uint64_t>(index), Stream::Detections);
  cv::VideoWriter writer;
  std::string video_file;
  cv::Mat image;
  FrameHook hook;
  // A video cut short (an error, a stop request) leaves no staging folder behind.
  struct StagingGuard {
    fs::path dir;
    ~StagingGuard() {
      std::error_code ec;
      if (!dir.empty()) fs::remove_all(dir, ec);
    }
  } guard;
  if (files) {
    staging = video_dir.parent_path() / (".staging-" + video_dir.filename().string());
    fs::remove_all(staging);
    guard.dir = staging;
    fs::create_directories(staging / VideoFolder::kFrames);
    if (settings.write_motion) fs::create_directories(staging / VideoFolder::kMotion);
    hook = [&](int k, const Scene& scene, const std::vector<Observation>& obs, const Scene* previous,
               const std::map<int, VehicleKind>& kinds) {
      const int frame = k + 1;
      throw_if_stop_requested("");
      kill_point("simulate frame");
      const auto t0 = std::chrono::steady_clock::now();
      render(video.world, scene, image);
      std::vector<unsigned char> bytes;
      const bool jpeg = settings.jpeg_quality > 0;
      if (jpeg)
        cv::imencode(".jpg", image, bytes, {cv::IMWRITE_JPEG_QUALITY, settings.jpeg_quality});
      else  // the fastest lossless setting measured (Huffman only: 25% faster than zlib level 1, 10% smaller)
        cv::imencode(".png", image, bytes, {cv::IMWRITE_PNG_COMPRESSION, 1, cv::IMWRITE_PNG_STRATEGY,
                                            cv::IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY});
      write_text_file(staging / VideoFolder::kFrames / fmt::format("{:06d}.{}", frame, jpeg ? "jpg" : "png"),
                      std::string(bytes.begin(), bytes.end()));
      if (settings.write_video) {
        if (!writer.isOpened() && video_file.empty()) {
          for (const auto& [codec, ext] : {std::pair{"mp4v", ".mp4"}, std::pair{"MJPG", ".avi"}}) {
            const fs::path p = staging / (std::string("video") + ext);
            if (writer.open(p.string(), cv::VideoWriter::fourcc(codec[0], codec[1], codec[2], codec[3]), rig.fps,
                            image.size())) {
              video_file = p.filename().string();
              break;
            }
          }
          if (video_file.empty()) video_file = "-";  // no codec: noted in the summary
        }
        if (writer.isOpened()) writer.write(image);
      }
      result.render_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      // motion/<frame>.flo: the true map of the frame (the motion from its predecessor).
      if (settings.write_motion && previous)
        write_flo(staging / VideoFolder::kMotion / fmt::format("{:06d}.flo", frame), dense_motion(*previous, scene));
      for (Detection& d : detect(obs, frame, K, settings.noise, det_rng)) detections.push_back(d);
      for (const Observation& o : obs) {
        if (!o.kept) continue;
        Detection g;
        g.frame = frame;
        g.id = o.id;
        g.box = o.box;
        g.score = 1;
        g.class_id = class_code(kinds.at(o.id));
        g.visibility = o.visible;
        truth.push_back(g);
      }
    };
  }
  result.tracks = process(video, settings, nullptr, hook);

  std::int64_t boxes = 0;
  for (const Track& t : result.tracks) boxes += static_cast<std::int64_t>(t.size());
  json summary{{"name", result.info.name},
               {"frames", result.frames},
               {"seconds", result.frames / rig.fps},
               {"layout", to_string(video.world.layout)},
               {"control", to_string(video.world.control)},
               {"ego_plan", video.plan.describe()},
               {"ego_turn", to_string(video.plan.turn)},
               {"ego_stop", video.plan.stop},
               {"ego_start_stopped", video.plan.start_stopped},
               {"ego_yield", video.plan.yield},
               {"ego_lead_vehicle", video.plan.lead},
               {"ego_stopped_seconds", std::round(video.stopped_seconds * 10) / 10},
               {"ego_yaw_change_deg", std::round(video.yaw_change * 1800 / 3.141592653589793) / 10},
               {"tracks", result.tracks.size()},
               {"boxes", boxes}};
  std::set<int> seen;
  for (const FrameRecord& f : video.frames)
    for (const VehicleSnapshot& v : f.vehicles)
      if (v.id != video.ego_id) seen.insert(v.id);
  summary["vehicles_simulated"] = seen.size();
  summary["rendered"] = files;
  result.rendered = files;
  if (files && settings.write_video) summary["video_file"] = video_file == "-" ? json(nullptr) : json(video_file);
  result.summary = summary;

  if (files) {
    if (writer.isOpened()) writer.release();
    write_mot(staging / VideoFolder::kDetections, detections);
    write_mot(staging / VideoFolder::kTruth, truth);
    std::string poses = "# frame yaw x z: camera ground pose, paper convention (x forward, z right, yaw positive left), "
                        "world frame centred on the junction\n";
    std::string odometry;
    const CameraPose& first = video.frames.front().camera;
    for (std::size_t k = 0; k < video.frames.size(); ++k) {
      const CameraPose& c = video.frames[k].camera;
      const Pose2 p = c.pose2();
      poses += fmt::format("{} {:.9g} {:.9g} {:.9g}\n", k + 1, p.yaw, p.x, p.z);
      const auto m = odometry_matrix(first, c);
      for (int i = 0; i < 12; ++i) odometry += fmt::format("{:.9g}{}", m[static_cast<std::size_t>(i)], i == 11 ? "\n" : " ");
    }
    write_text_file(staging / VideoFolder::kEgoPoses, poses);
    write_text_file(staging / VideoFolder::kOdometry, odometry);
    const json camera{{"fx", K.fx},
                      {"fy", K.fy},
                      {"cx", K.cx},
                      {"cy", K.cy},
                      {"width", K.width},
                      {"height", K.height},
                      {"fps", rig.fps},
                      {"camera_height_m", rig.height_m},
                      {"pitch_deg", rig.pitch_deg},
                      {"horizontal_fov_deg", K.horizontal_fov_deg()}};
    write_text_file(staging / VideoFolder::kCamera, camera.dump(2) + "\n");
    fs::remove_all(video_dir);
    fs::rename(staging, video_dir);
    guard.dir.clear();
  }
  return result;
}

SimulationReport simulate_set(const SimSettings& settings, const fs::path& out, const Shard& shard) {
  settings.validate("settings");
  const auto start = std::chrono::steady_clock::now();
  const OutputLock lock(out, shard.sharded() ? shard.tag() : "");
  // Splits first (they depend on the video list only), so each video knows its side.
  TrackSet set;
  for (int i = 0; i < settings.videos; ++i) {
    VideoInfo info;
    info.name = video_name(i);
    info.width = settings.scenario.camera.width;
    info.height = settings.scenario.camera.height;
    info.fps = settings.scenario.camera.fps;
    info.source = "simulator";
    set.videos.push_back(info);
  }
  split_by_video(set, settings.train_fraction, static_cast<unsigned>(settings.seed));

  // Every run, sharded or not, adds each video to OUT/store as it finishes (a shard through its
  // own metadata file, data/store.hpp) and writes its metadata file with the settings before the
  // first video, so a killed run's re-run checks the settings and skips the videos it finished.
  remove_stale_temp_files(out);
  const fs::path meta_path = out / (shard.sharded() ? "simulation." + shard.tag() + ".json" : "simulation.json");
  std::map<std::string, json> previous;
  SimulationReport report;
  if (fs::exists(meta_path)) {
    json j;
    try {
      j = json::parse(read_file(meta_path));
    } catch (const json::exception& e) {  // parse_error, and out_of_range for a number such as 1e400
      throw InputError(meta_path.string(), std::string("not valid JSON: ") + e.what());
    }
    const bool same = j.value("settings", json()) == settings.to_json() && j.value("seed", json()) == json(settings.seed);
    if (!same && shard.sharded())
      throw InputError(meta_path.string(), "was written with other settings: simulate into another `out`");
    if (same)
      for (const json& v : j.value("videos", json::array())) previous[v.value("name", "")] = v;
    else {
      // One process owns the whole folder: other settings start it over, as they always did.
      report.started_over = meta_path.string();
      fs::remove_all(out / "store");
    }
  } else if (!shard.sharded() && fs::exists(out / "store" / "store.json")) {
    throw InputError((out / "store").string(), "holds a track store but " + meta_path.filename().string() +
                                                   " is missing, so its settings are unknown: simulate into another `out`");
  }
  TrackStoreWriter writer(out / "store", shard.sharded() ? shard.tag() : "");
  std::vector<int> todo;
  json carried = json::array();  // summaries of videos an earlier run did
  for (int i = 0; i < settings.videos; ++i) {
    if (!shard.takes(static_cast<std::size_t>(i))) continue;
    const auto it = previous.find(video_name(i));
    if (!writer.has_video(video_name(i)) || it == previous.end()) {
      todo.push_back(i);
      continue;
    }
    carried.push_back(it->second);
  }
  const auto metadata = [&](const json& videos) {
    json meta{{"format", "fvl-simulation"}, {"version", kSimulatorVersion}, {"seed", settings.seed},
              {"settings", settings.to_json()}, {"videos", videos}};
    if (shard.sharded()) meta["shard"] = {{"index", shard.index}, {"count", shard.count}};
    return meta;
  };
  json written = carried;  // what the metadata file lists, updated as videos finish
  write_file_atomic(meta_path, metadata(written).dump(2) + "\n");
  const int count = static_cast<int>(todo.size());

  std::int64_t total_frames = 0;
  for (int i : todo) total_frames += video_frames(settings.scenario, settings.seed, i);
  const int jobs = job_threads(count, settings.jobs);
  std::vector<std::optional<VideoResult>> results(static_cast<std::size_t>(count));
  std::mutex mutex;
  int videos_done = 0;
  Progress bar("simulate", total_frames, "frames");
  try {
    run_jobs(count, jobs, [&](int k) {
      const int i = todo[static_cast<std::size_t>(k)];
      throw_if_stop_requested("");
      const bool files = settings.render && (settings.render_videos < 0 || i < settings.render_videos);
      VideoResult r = produce_video(settings, i, files ? out / "videos" / video_name(i) : fs::path());
      r.summary["split"] = to_string(set.videos[static_cast<std::size_t>(i)].split);
      std::lock_guard guard(mutex);
      // The summary first: a video the store lists always has one, so a re-run never redoes
      // it (a summary without tracks, from a kill between the two writes, is simply redone).
      written.push_back(r.summary);
      write_file_atomic(meta_path, metadata(written).dump(2) + "\n");
      writer.add_video(set.videos[static_cast<std::size_t>(i)], r.tracks, writer.has_video(video_name(i)));
      bar.advance(r.frames, fmt::format("{}/{} videos", ++videos_done, count));
      results[static_cast<std::size_t>(k)] = std::move(r);
    });
  } catch (const Stopped& e) {
    const std::size_t done = carried.size() + static_cast<std::size_t>(videos_done);
    throw Stopped(e.signal(), fmt::format("{} of {} videos are in {}; run the same command again to simulate the rest",
                                          done, carried.size() + todo.size(), (out / "store").string()));
  }
  bar.finish();

  report.videos = count;
  report.reused = static_cast<std::int64_t>(carried.size());
  json videos = carried;
  for (std::size_t k = 0; k < results.size(); ++k) {
    VideoResult& r = *results[k];
    videos.push_back(r.summary);
    report.frames += r.frames;
    report.render_seconds += r.render_seconds;
    if (r.rendered) report.rendered_frames += r.frames;
    for (const Track& t : r.tracks) {
      report.boxes += static_cast<std::int64_t>(t.size());
      ++report.tracks;
    }
  }
  if (!shard.sharded() && settings.stats) {
    const DatasetStats stats = compute_dataset_stats(read_track_store(out / "store"));
    stats.save(out / "stats");
    report.stats_text = stats.format_text();
  } else if (settings.stats) {
    report.stats_text = fmt::format("{}: no dataset statistics for one shard (once all are done, of the store {} into {})\n",
                                    shard.tag(), (out / "store").string(), (out / "stats").string());
  }
  std::sort(videos.begin(), videos.end(),
            [](const json& a, const json& b) { return a.value("name", "") < b.value("name", ""); });
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  json meta = metadata(videos);
  meta["complete"] = true;
  meta["totals"] = {{"videos", static_cast<int>(videos.size())},
                    {"frames", report.frames},
                    {"tracks", report.tracks},
                    {"boxes", report.boxes}};
  meta["timing"] = {{"seconds", report.seconds}, {"render_seconds", report.render_seconds},
                    {"rendered_frames", report.rendered_frames}, {"jobs", jobs}};
  if (shard.sharded()) meta["shard"]["simulated_now"] = count;
  write_file_atomic(meta_path, meta.dump(2) + "\n");
  return report;
}

}  // namespace fvl::sim

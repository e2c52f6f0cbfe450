#pragma once
// The built-in synthetic egocentric intersection world: HEV-I-like data on a fresh machine.
// `fvl simulate --videos N --seed S --out OUT` (apps/fvl/cmd_simulate.cpp) calls simulate_set,
// which writes, deterministically per seed (byte-identical store and detections for any --jobs):
//
//   OUT/simulation.json        settings, seed, version, per-video summary (layout, control, ego plan,
//                              vehicles, tracks, frames), timing
//   OUT/store/                 a track store (data/store.hpp): per video (name sim0000, sim0001, ...;
//                              VideoInfo source "simulator", 1280x640, fps 10; split 70/30 by video
//                              with fvl::split_by_video(set, 0.7, seed)) its tracks:
//                                frame_id  1-based like MOT; a vehicle hidden or out of view for a
//                                          while keeps its id and has a gap in its frames
//                                bbox      the true (amodal) box clipped to the image
//                                label     "Car", "Van" or "Truck"
//                                ego_motion the camera's ground pose per frame, Pose2 {yaw, x, z} in
//                                          the paper's convention in a world frame fixed per video
//                                          (centred on the junction; sim/camera_rig.hpp)
//                                flow      O_t from the true motion field (sim/motion_field.hpp): the
//                                          motion from frame t-1 to frame t on frame t's grid
//                                          (data/track.hpp), sampled at
//                                          fvl::roi_sample_points(X_t, RoiGridSpec{}, W, H), mean per
//                                          cell, (u, v) pixels per frame. The first frame: the map
//                                          of frame 2 sampled at X_1. A perfect
//                                          FlowEstimator::causal_flow(t-1, t) gives the same.
//   OUT/videos/<video>/        unless --no-render; with --render-videos K only for the first K videos
//                              (sim0000 .. K-1). Written whole: built in a hidden folder, then renamed.
//                              The names are data/video_folder.hpp's.
//     frames/000001.png ...    rendered frames, 1-based, matching the MOT frame numbers (with
//                              jpeg_quality > 0: 000001.jpg ..., as a dashcam records: a quarter of
//                              the disk and of the decoding time; docs/RESULTS.md measures what it
//                              does to the flow)
//     detections.txt           noisy detections, MOT `frame,-1,x,y,w,h,score,-1,-1` (sim/detection_noise.hpp)
//     gt.txt                   ground truth, MOT `frame,id,x,y,w,h,1,3,visibility` (3 = car for every
//                              vehicle kind; the store has the kind)
//     ego_poses.txt            "frame yaw x z" per line after a '#' header line
//     odometry.txt             a 3x4 camera-to-world matrix per frame, 12 numbers row-major, KITTI
//                              odometry style: the world is the camera frame of frame 1 (OpenCV axes)
//     camera.json              {"fx","fy","cx","cy","width","height","fps","camera_height_m","pitch_deg",
//                              "horizontal_fov_deg"}
//     motion/000002.flo ...    with --write-motion: the true dense map of each frame t, the motion
//                              t-1 -> t on frame t (Middlebury .flo), for frames 2 .. N; the folder
//                              can be given to fvl extract as precomputed flow
//     video.mp4 (or .avi)      with --video: the frames as a video file
//   OUT/stats/                 dataset statistics like the paper's Fig. 3 (data/dataset_stats.hpp)
//
// Ground-truth boxes are kept when the clipped box is at least min_width x min_height pixels and
// at least min_visible of the vehicle is visible (sim/visibility.hpp).

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "fvl/core/shard.hpp"
#include "fvl/data/detections.hpp"
#include "fvl/data/track.hpp"
#include "fvl/sim/detection_noise.hpp"
#include "fvl/sim/scenario.hpp"
#include "fvl/sim/visibility.hpp"

namespace fvl::sim {

inline constexpr const char* kSimulatorVersion = "fvl-sim 1";

struct SimSettings {
  int videos = 20;
  std::uint64_t seed = 0;
  ScenarioSpec scenario;
  VisibilitySpec visibility;
  DetectionNoise noise;
  bool render = true;         ///< frames, detections, gt and the other per-video files
  int render_videos = -1;     ///< with render: only videos 0 .. K-1 get their files (-1 = all); the store has all
  bool write_motion = false;  ///< dense true motion per frame (.flo)
  bool write_video = false;   ///< a video file of the frames
  /// 0: frames as lossless PNG; 1..100: as JPEG of that quality. A paper-sized world is 45 GB of
  /// PNG at 1280 x 640 (0.56 MB a frame).
  int jpeg_quality = 0;
  bool stats = true;          ///< OUT/stats
  int jobs = 0;               ///< videos simulated in parallel; 0 = all cores
  double train_fraction = 0.7;

  nlohmann::json to_json() const;
  /// Reads the keys of to_json() present in `j` (a --config file); unknown keys are an error.
  void update_from_json(const nlohmann::json& j, const std::string& where);
  /// Throws InputError naming `where` and the setting at fault.
  void validate(const std::string& where) const;
};

/// One video's results: its store entry, and what the summary says of it.
struct VideoResult {
  VideoInfo info;
  std::vector<Track> tracks;
  nlohmann::json summary;
  std::int64_t frames = 0;
  double render_seconds = 0;  ///< time spent rendering and encoding frames
  bool rendered = false;      ///< its per-video files were written
};

std::string video_name(int index);

/// Simulates video `index` and, when `video_dir` is not empty and settings.render, writes its
/// per-video files there (whole: via a hidden staging folder).
VideoResult produce_video(const SimSettings& settings, int index, const std::filesystem::path& video_dir);

/// The ground-truth observations of a simulated video as tracks (store layout), with flow
/// features; `observations[k]` are the kept observations of frame k. Exposed for tests.
std::vector<Track> tracks_of(const SimulatedVideo& video, const SimSettings& settings,
                             std::vector<std::vector<Observation>>* observations = nullptr);

struct SimulationReport {
  std::int64_t videos = 0;  ///< simulated by this call (a re-run skips those done)
  std::int64_t reused = 0;  ///< videos an earlier run of the same settings had finished
  /// The metadata file of an earlier run with other settings, whose store was started over
  /// (empty: none). For the caller to say.
  std::string started_over;
  std::int64_t frames = 0, tracks = 0, boxes = 0;
  std::int64_t rendered_frames = 0;  ///< frames of the videos that were rendered
  double seconds = 0, render_seconds = 0;
  /// The dataset statistics as text (DatasetStats::format_text), or for a shard why it has none;
  /// empty without settings.stats. For the caller to print.
  std::string stats_text;
};

/// Writes the whole output contract of the header comment under `out`, holding OUT's lock
/// (core/lock.hpp). Each video is added to OUT/store as it finishes, and OUT/simulation.json
/// (with the settings) is written before the first, so a re-run of a killed or stopped run
/// skips the videos it finished; other settings start an unsharded folder over. A shard
/// (core/shard.hpp) simulates its videos only, through its own metadata file
/// (store.shard-I-of-N.json, data/store.hpp), writes OUT/simulation.shard-I-of-N.json, refuses
/// other settings, and writes no stats. Every video is the same as in an unsharded run: a video
/// depends on the seed and its number only. A stop request (core/stop.hpp) throws Stopped once
/// the videos being written are abandoned; the finished ones stay.
SimulationReport simulate_set(const SimSettings& settings, const std::filesystem::path& out,
                              const Shard& shard = {});

}  // namespace fvl::sim

#pragma once
// The paper's input pipeline (Experiments, "Dataset"), per video: detections -> SORT tracks ->
// dense flow of each pair of frames -> ROI pooling of O_t at each track box -> ego poses (visual
// odometry, or the user's odometry) -> tracks in the track store (data/store.hpp). And the
// runner over many videos: one progress bar per video, videos in parallel (--jobs), a failing
// video reported and skipped while the others finish, videos already in the store skipped.

#include <filesystem>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "fvl/data/detections.hpp"
#include "fvl/data/track.hpp"
#include "fvl/geometry/roi_grid.hpp"
#include "fvl/perception/detector.hpp"
#include "fvl/perception/flow.hpp"
#include "fvl/perception/frame_source.hpp"
#include "fvl/perception/odometry.hpp"
#include "fvl/perception/tracker.hpp"
#include "fvl/perception/visual_odometry.hpp"

namespace fvl {
class ProgressBar;
}

namespace fvl::perception {

/// Where a video's inputs are.
struct VideoInput {
  std::string name;                            ///< the video's name in the store
  /// Folder of images, one per frame, in name order, or a video file (perception/frame_source.hpp:
  /// frames 1, 2, ...).
  std::filesystem::path frames;
  /// MOT or KITTI-detector text (data/detections.hpp); unused when ExtractOptions::detector is set.
  std::filesystem::path detections;
  std::optional<std::filesystem::path> odometry;  ///< pose file, CAN CSV or oxts (odometry.hpp)
  std::optional<std::filesystem::path> camera;    ///< camera.json or KITTI calib
  /// Precomputed flow: <frame stem>.flo = the map of frame t, the motion t-1 -> t on frame t
  /// (data/track.hpp; the first frame's file is not read: it reuses the second frame's map).
  std::optional<std::filesystem::path> flow_dir;
  Split split = Split::Unassigned;                ///< train/test side, stored with the video
  /// Frame rate; none: the video file's, else the camera file's (10 by default). Last, so that
  /// positional initialisers written before it keep their meaning.
  std::optional<double> fps{};
};

enum class EgoSource {
  Auto,      ///< the odometry file when there is one, else visual odometry
  Odometry,  ///< the odometry file (an error when there is none)
  Vo,        ///< visual odometry, even when odometry is given (its step lengths then set the scale)
  None,      ///< no ego poses in the store
};
EgoSource parse_ego_source(const std::string& s, const std::string& where = "--ego");

struct ExtractOptions {
  SortOptions sort;
  bool backfill = true;       ///< keep a track's tentative frames (tracker.hpp)
  int min_track_frames = 2;   ///< shorter tracks are not stored
  /// Frames a track missed (SORT coasting, up to max_age) filled by linear interpolation of the
  /// box, up to this many in a row; 0 keeps the gaps (windows then split there). A detector that
  /// misses 8% of boxes would otherwise cut most tracks shorter than the 20 frames of a window.
  int fill_gaps = 3;
  FlowOptions flow;
  RoiGridSpec roi;            ///< context 1.2 by default (geometry/roi_grid.hpp explains why)
  VoOptions vo;               ///< camera height and pitch come from the camera file when it has them
  EgoSource ego = EgoSource::Auto;
  std::string source = "extract";  ///< VideoInfo::source
  /// Detect the vehicles on the frames with this model (perception/detector.hpp) instead of
  /// reading VideoInput::detections.
  std::optional<DetectorOptions> detector;
};

/// Inserts linearly interpolated boxes where `t` skips at most `max_gap` frames in a row; longer
/// gaps stay (the track is then two runs, never bridged). Returns, per frame of the filled
/// trajectory, 1 where the box was interpolated (Track::interpolated: such a box used a later
/// frame, so no window ends there).
std::vector<std::uint8_t> fill_track_gaps(Trajectory& t, int max_gap);

/// Seconds each stage of the pipeline took on one video (wall clock, on the extracting thread).
struct StageSeconds {
  double detect = 0;  ///< the detector pass, its frame decoding included (0 with detection files)
  double read = 0;    ///< decoding the frames for flow and odometry (grey)
  double track = 0;   ///< SORT and gap filling
  double flow = 0;    ///< dense flow of each pair (0 with precomputed .flo files: their reading is in `read`)
  double pool = 0;    ///< ROI pooling of O_t at the track boxes
  double vo = 0;      ///< visual odometry, or reading the odometry file
  double total = 0;   ///< the whole video, the above and the rest (tracks assembled)
  StageSeconds& operator+=(const StageSeconds& o);
};

/// What extracting one video gave.
struct ExtractedVideo {
  VideoInfo info;
  std::vector<Track> tracks;
  std::vector<Pose2> ego;            ///< per frame (empty with EgoSource::None)
  std::string ego_source;            ///< "visual odometry", "odometry <file>", ...
  std::string camera_source;
  int vo_held_frames = 0;            ///< frames where VO held its motion
  int detections = 0;                ///< boxes detected or read
  int frames = 0;
  StageSeconds seconds;
};

/// The settings that decide what extract_video writes (SORT, gap filling, flow, the ROI grid, the
/// visual odometry, the ego source, the detector), as run_extraction records them in the store
/// (extract.json) so that a re-run with other settings is refused instead of mixing two
/// pipelines' tracks in one store.
nlohmann::json extraction_settings(const ExtractOptions& options);

/// Runs the pipeline on one video. Throws InputError naming the file at fault (an unreadable
/// frame, a missing or malformed detections file, a frame of another size). With a detector the
/// progress advances twice per frame (detection pass, then flow and odometry).
ExtractedVideo extract_video(const VideoInput& input, const ExtractOptions& options, ProgressBar* progress = nullptr);

/// The videos under `dir`, one folder each laid out as data/video_folder.hpp describes (a folder
/// without frames is skipped): frames, detections, and when present odometry, camera and flow/;
/// motion/ is not used (it is the true flow). Sorted by name.
std::vector<VideoInput> discover_videos(const std::filesystem::path& dir);

struct VideoOutcome {
  std::string name;
  enum Status { Done, Skipped, Failed } status = Done;
  std::string message;  ///< the error for Failed; a summary for Done
  int tracks = 0, frames = 0;
  double seconds = 0;
  StageSeconds stages;  ///< of a Done video
};

/// "detect 14.2, read 310, SORT 9000, flow 25.1, O_t 2100, VO 40.3; whole 8.1 frames/s": each
/// stage's frames per second over `frames` frames, then the whole pipeline's.
std::string stage_speed_summary(const StageSeconds& s, int frames);

/// Extracts every video not yet in the store at `store_dir` (unless `replace`), `jobs` at a time,
/// adding each to the store as soon as it is done (so an interrupted run keeps what it finished).
/// A video that fails is reported in its outcome and the others go on. `store_part` names this
/// process's metadata file when several write the store at once (TrackStoreWriter; a shard's tag).
/// Holds the store's lock (core/lock.hpp) and removes the temporaries killed runs left in it; a
/// stop request (core/stop.hpp) abandons the videos in progress and throws Stopped.
std::vector<VideoOutcome> run_extraction(const std::vector<VideoInput>& videos, const ExtractOptions& options,
                                         const std::filesystem::path& store_dir, int jobs, bool replace = false,
                                         const std::string& store_part = "");

}  // namespace fvl::perception

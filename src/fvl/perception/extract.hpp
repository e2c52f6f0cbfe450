#pragma once
// What the paper's input pipeline (Experiments, "Dataset") reads of a video and how it is set:
// detections -> SORT tracks -> dense flow of each pair of frames -> ROI pooling of O_t at each
// track box -> ego poses (visual odometry, or the user's odometry). The pipeline itself, frame by
// frame, is pipeline/perception.hpp; `fvl extract` (pipeline/extract.hpp) writes its tracks to a
// track store.

#include <filesystem>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "fvl/core/setting.hpp"
#include "fvl/data/detections.hpp"
#include "fvl/data/track.hpp"
#include "fvl/geometry/roi_grid.hpp"
#include "fvl/perception/detector.hpp"
#include "fvl/perception/flow.hpp"
#include "fvl/perception/frame_source.hpp"
#include "fvl/perception/odometry.hpp"
#include "fvl/perception/tracker.hpp"
#include "fvl/perception/visual_odometry.hpp"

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
EgoSource parse_ego_source(const std::string& s, const std::string& where = setting("ego"));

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

/// The settings that decide what the extraction writes (SORT, gap filling, flow, the ROI grid, the
/// visual odometry, the ego source, the detector), as run_extraction records them in the store
/// (extract.json) so that a re-run with other settings is refused instead of mixing two
/// pipelines' tracks in one store.
nlohmann::json extraction_settings(const ExtractOptions& options);

/// The videos under `dir`, one folder each laid out as data/video_folder.hpp describes (a folder
/// without frames is skipped): frames, detections, and when present odometry, camera and flow/;
/// motion/ is not used (it is the true flow). Sorted by name.
std::vector<VideoInput> discover_videos(const std::filesystem::path& dir);

}  // namespace fvl::perception

#pragma once
// `fvl predict`: the pipeline over one recorded drive with the drawing and CSV sinks
// (prediction_files.hpp). Where the tracks come from decides the front of the pipeline:
//  - a track store (`store`): its tracks, O_t and ego poses as extracted, replayed frame by frame
//    (replay.hpp), the frames (if given) only drawn on;
//  - a detections file: boxes with track ids as given, or boxes without (id -1) tracked here with
//    SORT; O_t from the frames when a model reads it; the car's poses from `poses`;
//  - neither: the whole dashcam path, the detector, SORT, flow and O_t, visual odometry
//    (perception.hpp), and the tracks of the run go to OUT/store as `fvl extract` writes them.
// In every case the models see each frame as the car would have had it (causal), and the true
// future drawn is each track's own later boxes, or those of a truth file's track.

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "fvl/perception/extract.hpp"
#include "fvl/pipeline/perception.hpp"
#include "fvl/pipeline/prediction_files.hpp"
#include "fvl/pipeline/run.hpp"

namespace fvl {
class Progress;
}

namespace fvl::pipeline {

/// The files of one recorded drive.
struct DriveFiles {
  std::filesystem::path frames;      ///< folder of images or a video file
  std::filesystem::path store;       ///< a track store (replaces detections and poses)
  std::filesystem::path detections;  ///< boxes with track ids (MOT), or detections (id -1) to track
  std::filesystem::path truth;       ///< optional: true boxes with track ids (MOT), drawn as the true future
  std::filesystem::path poses;       ///< optional, with detections: ego poses by frame (read_ego_poses_by_frame)
  std::filesystem::path camera;      ///< optional, for the visual odometry of the detector path
  std::string video;                 ///< the video's name; empty: the frames folder's (its parent's when it is "frames")
  double fps = 0;                    ///< frames per second; 0: the video file's, else the camera's, else 10
};

struct DriveResult {
  PictureResult pictures;
  RunStats stats;
  /// The detector path's tracks, as written to OUT/store.
  std::optional<ExtractedVideo> extracted;
  std::filesystem::path store;
};

/// Whether the drive's tracks carry the car's ego poses (the default models depend on it): the
/// store's tracks all have them, poses are given, or visual odometry runs (the detector path).
bool drive_has_ego(const DriveFiles& files);

/// Runs the drive through `predict`'s models into the picture files of `pictures` (and `extra`
/// sinks). `perception`: the detector path's settings (its detector resolved) and SORT's for
/// detections without ids. Errors name the file or option; a stop request ends the run with
/// every output whole and throws Stopped.
DriveResult predict_drive(const DriveFiles& files, PredictOptions predict, PictureOptions pictures,
                          const perception::ExtractOptions& perception, const std::vector<Sink*>& extra = {},
                          Progress* progress = nullptr);

/// The longest delta of the models (10 for those that take any): the planned E's length.
int longest_future(const std::vector<std::shared_ptr<Predictor>>& models);

}  // namespace fvl::pipeline
